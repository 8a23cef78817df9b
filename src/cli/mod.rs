//! The `hfpc` subcommands, one file per group; `src/main.rs` only dispatches.

pub mod simulate;
