//! The hfpc bus contract: what a plant, a controller, an estimator or a hardware driver must
//! agree on to talk over iceoryx2 (documented service by service in `docs/bus.md`).
//!
//! - [`messages`]: `#[repr(C)]` payloads with versioned iceoryx2 type names, fault and flag bits.
//! - [`names`]: service names under a deployment root, the roles, the QoS constants.
//! - [`validate`]: typed refusal of NaN, wrong counts and out-of-range values, against
//!   [`Limits`] that the deployment computes (this crate knows no configuration file).
//! - [`declare`]: the one declaration each message and constant is written in, from which
//!   the layout, the JSON form and Schema ([`codec`], feature `json`) and the Python mirror
//!   ([`python`]) all come.
//!
//! Depends on iceoryx2 (for the zero-copy derive and type names) and serde only; serde_json
//! with the feature `json` (recorders and tools; a driver does not need it).

#[macro_use]
pub mod declare;
#[cfg(feature = "json")]
pub mod codec;
pub mod messages;
pub mod names;
pub mod python;
pub mod validate;

pub use messages::*;
pub use names::*;
pub use validate::{Limits, Refusal};
