//! `mpcrl bench sim`.
use std::process::ExitCode;

use clap::Args;

#[derive(Debug, Args)]
pub struct BenchSimArgs {}

impl BenchSimArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl bench sim` is not built yet")
    }
}
