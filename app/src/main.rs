//! `mpcrl`: the workbench binary. Every subcommand is a thin shell over the library crates;
//! each area owns one module under `cmd/`.

mod cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// MPC-guided reinforcement learning workbench.
#[derive(Debug, Parser)]
#[command(name = "mpcrl", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train a policy with PPO on a registered task.
    Train(cmd::learn::TrainArgs),
    /// Run a trained policy headlessly and print rollout metrics.
    Play(cmd::learn::PlayArgs),
    /// Evaluate a checkpoint with a protocol (velocity RMSE, push recovery).
    Eval(cmd::learn::EvalArgs),
    /// Export the actor of a checkpoint to ONNX.
    Export(cmd::learn::ExportArgs),
    /// Record a headless run to MCAP.
    Record(cmd::record::RecordArgs),
    /// Compare two recordings within tolerances (exit 0 within, 1 not, 2 unreadable).
    Compare(cmd::recordings::CompareArgs),
    /// Summarise a recording: channels, counts, time range, config, truncation.
    Inspect(cmd::recordings::InspectArgs),
    /// Open the workbench GUI.
    Gui(cmd::gui::GuiArgs),
    /// Render a task or a recording off-screen to PNG frames.
    Render(cmd::gui::RenderArgs),
    /// Solve MPC problems from JSON files.
    #[command(subcommand)]
    Mpc(cmd::mpc::MpcCommand),
    /// Benchmarks of the hot paths (MPC solver, physics).
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Batched pi^n MPC against Clarabel solving the same batch sequentially.
    Mpc(cmd::mpc::BenchMpcArgs),
    /// Env steps per second of the batched rapier simulation.
    Sim(cmd::sim::BenchSimArgs),
}

fn main() -> ExitCode {
    quiet_broken_pipe();
    init_logging();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(a) => a.run(),
        Command::Play(a) => a.run(),
        Command::Eval(a) => a.run(),
        Command::Export(a) => a.run(),
        Command::Record(a) => a.run(),
        Command::Compare(a) => a.run(),
        Command::Inspect(a) => a.run(),
        Command::Gui(a) => a.run(),
        Command::Render(a) => a.run(),
        Command::Mpc(c) => c.run(),
        Command::Bench(BenchCommand::Mpc(a)) => a.run(),
        Command::Bench(BenchCommand::Sim(a)) => a.run(),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(2)
        }
    }
}

/// `mpcrl inspect run.mcap | head` closes stdout early; Rust's `println!` then panics. A closed
/// pipe is the reader's choice, not an error: end quietly (exit 0) instead of printing a panic.
fn quiet_broken_pipe() {
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or_default();
        if message.contains("Broken pipe") {
            std::process::exit(0);
        }
        default_hook(info);
    }));
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("MPCRL_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}
