//! Opening the Zenoh session of a bridge (Zenoh's blocking API: its own tokio runtime runs
//! behind it in this process only).

use crate::{BridgeError, BridgeOptions};
use zenoh::Wait;

/// Open a Zenoh session with `opts` (mode, endpoints, scouting, an optional Zenoh file).
pub fn open_session(opts: &BridgeOptions) -> Result<zenoh::Session, BridgeError> {
    let cfg = opts.zenoh_config()?;
    zenoh::open(cfg)
        .wait()
        .map_err(|e| BridgeError::zenoh("open session", e))
}
