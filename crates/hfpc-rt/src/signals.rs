//! Termination handling: SIGINT, SIGTERM (and SIGHUP) set a flag that every loop polls, so a
//! service leaves its loop, drops its ports (iceoryx2 removes them) and exits 0 within a
//! second. iceoryx2's own handler is disabled in every hfpc node
//! (`SignalHandlingMode::Disabled`): iceoryx2 0.10 installs its own SIGINT/SIGTERM handler
//! otherwise, and a process then does not see the signal.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

static TERMINATE: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<Result<(), String>> = OnceLock::new();

/// Install the handler (idempotent). Fails only when another handler was installed by other
/// code.
pub fn install() -> Result<(), String> {
    INSTALLED
        .get_or_init(|| {
            ctrlc::set_handler(|| TERMINATE.store(true, Ordering::SeqCst))
                .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))
        })
        .clone()
}

/// True once SIGINT/SIGTERM/SIGHUP arrived (or [`request`] was called).
pub fn termination_requested() -> bool {
    TERMINATE.load(Ordering::Relaxed)
}

/// Request termination from inside the process.
pub fn request() {
    TERMINATE.store(true, Ordering::SeqCst);
}
