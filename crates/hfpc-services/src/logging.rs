//! tracing initialisation: human-readable or JSON lines on stderr (`runtime.log_format`),
//! filtered by `RUST_LOG` (default `info`).

use hfpc_config::LogFormat;
use tracing_subscriber::EnvFilter;

/// Install the global subscriber (a second call is a no-op).
pub fn init(format: LogFormat) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Human => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}
