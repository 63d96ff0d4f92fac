//! Subcommands of this area (being built).
use std::process::ExitCode;

use clap::Args;

#[derive(Debug, Args)]
pub struct TrainArgs {}

impl TrainArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl train` is not built yet")
    }
}

#[derive(Debug, Args)]
pub struct PlayArgs {}

impl PlayArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl play` is not built yet")
    }
}

#[derive(Debug, Args)]
pub struct EvalArgs {}

impl EvalArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl eval` is not built yet")
    }
}

#[derive(Debug, Args)]
pub struct ExportArgs {}

impl ExportArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl export` is not built yet")
    }
}
