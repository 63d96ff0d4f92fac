//! Subcommands of this area (being built).
use std::process::ExitCode;

use clap::Args;

#[derive(Debug, Args)]
pub struct CompareArgs {}

impl CompareArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl compare` is not built yet")
    }
}

#[derive(Debug, Args)]
pub struct InspectArgs {}

impl InspectArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl inspect` is not built yet")
    }
}
