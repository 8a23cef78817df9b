//! `hfpc`: the command line of an hfpc deployment (the only crate that parses arguments with
//! clap or chooses what the terminal shows), and the analysis of recordings. The libraries it composes are the workspace's crates
//! (`docs/architecture.md`).
#![forbid(unsafe_op_in_unsafe_fn)]

pub mod cli;
pub mod recording;
