//! Subcommands of this area (being built).
use std::process::ExitCode;

use clap::Args;

#[derive(Debug, Args)]
pub struct GuiArgs {}

impl GuiArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl gui` is not built yet")
    }
}

#[derive(Debug, Args)]
pub struct RenderArgs {}

impl RenderArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        anyhow::bail!("`mpcrl render` is not built yet")
    }
}
