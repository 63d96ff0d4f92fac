//! `mpcrl mpc solve` and `mpcrl bench mpc`.
use std::process::ExitCode;

use clap::{Args, Subcommand};

#[derive(Debug, Subcommand)]
pub enum MpcCommand {
    /// Solve a problem batch given as JSON (format: mpc/README.md).
    Solve(SolveArgs),
}

#[derive(Debug, Args)]
pub struct SolveArgs {}

impl MpcCommand {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl mpc solve` is not built yet")
    }
}

#[derive(Debug, Args)]
pub struct BenchMpcArgs {}

impl BenchMpcArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl bench mpc` is not built yet")
    }
}
