//! Subcommands of this area (being built).
use std::process::ExitCode;

use clap::Args;

#[derive(Debug, Args)]
pub struct RecordArgs {}

impl RecordArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl record` is not built yet")
    }
}
