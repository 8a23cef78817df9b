//! The `hfpc` command line: one module per subcommand group; `src/main.rs` only dispatches.

pub mod bench;
pub mod bench_viewer;
pub mod bridge;
pub mod model;
pub mod plant;
pub mod plot;
pub mod record;
pub mod replay;
pub mod run;
pub mod run_summary;
pub mod safety;
pub mod simulate;
pub mod stats;
pub mod view;

/// An error of a subcommand: printed on stderr, exit code 2 (bad input).
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The robot model or its parameter file is invalid.
    #[error(transparent)]
    Model(#[from] hfpc_model::ModelError),
    /// The deployment config is invalid.
    #[error(transparent)]
    Config(#[from] hfpc_config::ConfigError),
    /// The plant refused an input or could not run.
    #[error(transparent)]
    Plant(#[from] hfpc_sim::PlantError),
    /// A command-line value is invalid.
    #[error("invalid --{option}: {reason}")]
    BadValue {
        /// Option name without dashes.
        option: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A computed value is not finite (inputs out of range).
    #[error("result '{what}' is not finite (inputs out of range?)")]
    NonFiniteResult {
        /// Which output.
        what: &'static str,
    },
}

/// Parses a comma-separated list of finite numbers for option `option`.
pub fn parse_list(option: &'static str, text: &str) -> Result<Vec<f64>, CliError> {
    text.split(',')
        .enumerate()
        .map(|(i, s)| {
            let v: f64 = s.trim().parse().map_err(|_| CliError::BadValue {
                option,
                reason: format!("item {} '{}' is not a number", i + 1, s.trim()),
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(CliError::BadValue {
                    option,
                    reason: format!("item {} is not finite ({v})", i + 1),
                })
            }
        })
        .collect()
}
