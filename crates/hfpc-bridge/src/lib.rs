//! The hfpc bus across hosts over Zenoh (`hfpc bridge`, docs/deploy.md "Across hosts").
//!
//! Two halves, each its own non-real-time process (Zenoh's tokio runtime never enters the
//! plant, controller or estimator, whose only trace of a bridge is one more subscriber per
//! service):
//!
//! - [`Exporter`], on the robot host: subscribes to the chosen services of `<root>` (queues of
//!   [`hfpc_bus::RECORDER_BUFFER_DEPTH`], as the recorder does) and publishes every message on
//!   the Zenoh key `hfpc/<root>/<service>` as its JSON form ([`hfpc_msgs::codec`], encoding
//!   `application/json;<type name>`). The only thing it takes from the wire is
//!   `hfpc/<root>/safety`: an e-stop is always forwarded to the local `<root>/safety`; an enable
//!   only with `allow_remote_commands`; anything else is refused and counted.
//! - [`Importer`], on a remote host: subscribes to `hfpc/<remote root>/**` and republishes each
//!   message, decoded, on the local bus under another root, so `hfpc stats`, `hfpc record` and
//!   `hfpc view` work there unchanged; an e-stop or enable raised on the local `<root>/safety`
//!   (`hfpc estop` / `hfpc enable`) is sent to the robot's bridge.

mod error;
mod export;
mod import;
mod keys;
mod options;
mod session;

pub use error::BridgeError;
pub use export::{ExportReport, Exporter};
pub use import::{ImportReport, Importer, IMPORT_QUEUE};
pub use keys::{Carried, KeySpace, WIRE_PREFIX};
pub use options::{BridgeOptions, Mode};
pub use session::open_session;
