//! `mpcrl mpc solve` and `mpcrl bench mpc`: thin shells over `mpcrl_mpc::{io, bench}`.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand, ValueEnum};
use mpcrl_mpc::bench::{
    BenchConfig, run_bench, run_scaling, scaling_header, scaling_row, table_header, table_row,
};
use mpcrl_mpc::io::{Backend, check_against_reference, read_batch, solve_batch, write_solutions};
use mpcrl_mpc::{PiMpcSettings, StepForm};

#[derive(Debug, Subcommand)]
pub enum MpcCommand {
    /// Solve a problem batch given as JSON (format: mpc/README.md).
    Solve(SolveArgs),
}

/// Backend choice.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SolverArg {
    /// Batched pi^n MPC (ADMM).
    Pimpc,
    /// Clarabel interior point, one env after the other.
    Clarabel,
}

/// How a pi^n MPC step applies its per-stage inverse, H_k for the x-bar step, M_k for the
/// delta-u step (mpc/README.md, design decisions 15 and 16).
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum StepFormArg {
    /// Woodbury form through A_k, B_k and an nx x nx inverse.
    LowRank,
    /// Dense inverse (nb x nb for H_k, nu x nu for M_k).
    Dense,
}

impl From<StepFormArg> for StepForm {
    fn from(a: StepFormArg) -> Self {
        match a {
            StepFormArg::LowRank => StepForm::LowRank,
            StepFormArg::Dense => StepForm::Dense,
        }
    }
}

/// Precision of the pi^n MPC solver.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PrecisionArg {
    F32,
    F64,
}

#[derive(Debug, Args)]
pub struct SolveArgs {
    /// Problem batch JSON.
    #[arg(long)]
    input: PathBuf,
    /// Where to write the solutions JSON.
    #[arg(long)]
    output: PathBuf,
    /// Backend.
    #[arg(long, value_enum, default_value = "pimpc")]
    solver: SolverArg,
    /// Precision of pimpc.
    #[arg(long, value_enum, default_value = "f32")]
    precision: PrecisionArg,
    /// ADMM iteration cap.
    #[arg(long, default_value_t = 200)]
    max_iter: u32,
    /// ADMM residual tolerance (0 = always run max_iter).
    #[arg(long, default_value_t = 1e-3)]
    eps: f64,
    /// ADMM penalty rho.
    #[arg(long, default_value_t = 1.0)]
    rho: f64,
    /// Factor on the cost-based input scaling (1.0 = reference pi^n MPC).
    #[arg(long, default_value_t = 1.0)]
    input_scale: f64,
    /// Over-relaxation alpha in (0, 2) (1.0 = none).
    #[arg(long, default_value_t = 1.0)]
    relaxation: f64,
    /// Residual-balancing rho per env.
    #[arg(long)]
    adaptive_rho: bool,
    /// How the x-bar step applies H_k.
    #[arg(long, value_enum, default_value = "low-rank")]
    state_step: StepFormArg,
    /// How the delta-u step applies M_k (low-rank pays with many inputs, e.g. hands).
    #[arg(long, value_enum, default_value = "dense")]
    input_step: StepFormArg,
    /// Active-set polish after ADMM, rounds per env (0 = off): envs whose KKT conditions
    /// hold get the exact QP solution (box constraints only; mpc/README.md, decision 24).
    #[arg(long, default_value_t = 0)]
    polish_rounds: u32,
    /// Also solve with Clarabel and print the per-env differences.
    #[arg(long)]
    check: bool,
}

impl MpcCommand {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        match self {
            MpcCommand::Solve(a) => a.run(),
        }
    }
}

impl SolveArgs {
    fn run(self) -> anyhow::Result<ExitCode> {
        let batch = read_batch(&self.input)?;
        let backend = match (self.solver, self.precision) {
            (SolverArg::Clarabel, _) => Backend::Clarabel,
            (SolverArg::Pimpc, PrecisionArg::F32) => Backend::PiMpcF32,
            (SolverArg::Pimpc, PrecisionArg::F64) => Backend::PiMpcF64,
        };
        let settings = PiMpcSettings {
            max_iter: self.max_iter,
            eps: self.eps,
            rho: self.rho,
            input_scale: self.input_scale,
            relaxation: self.relaxation,
            adaptive_rho: self.adaptive_rho,
            state_step: self.state_step.into(),
            input_step: self.input_step.into(),
            final_polish_rounds: self.polish_rounds,
            ..PiMpcSettings::default()
        };
        let t = std::time::Instant::now();
        let sols = solve_batch(&batch, backend, settings)?;
        let secs = t.elapsed().as_secs_f64();
        write_solutions(&self.output, &sols)?;
        let mut counts = std::collections::BTreeMap::new();
        for s in &sols.solutions {
            *counts.entry(s.status.name()).or_insert(0usize) += 1;
        }
        let summary: Vec<String> = counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
        println!(
            "{} envs solved by {} in {:.1} ms: {}",
            sols.solutions.len(),
            sols.solver,
            secs * 1e3,
            summary.join(", ")
        );
        println!("wrote {}", self.output.display());
        if self.check {
            println!(
                "{:>5} {:>16} {:>16} {:>14} {:>14}",
                "env", "status", "clarabel", "max |du|", "max |dx|"
            );
            for r in check_against_reference(&batch, &sols.solutions)? {
                println!(
                    "{:>5} {:>16} {:>16} {:>14.3e} {:>14.3e}",
                    r.env,
                    r.status.name(),
                    r.reference_status.name(),
                    r.max_input_diff,
                    r.max_state_diff
                );
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}

fn parse_list(s: &str) -> Result<Vec<usize>, String> {
    s.split(',')
        .map(|t| t.trim().parse::<usize>().map_err(|e| format!("`{t}`: {e}")))
        .collect()
}

#[derive(Debug, Args)]
pub struct BenchMpcArgs {
    /// Env counts, comma separated.
    #[arg(long, default_value = "1,64,512,4096")]
    envs: String,
    /// Horizons, comma separated.
    #[arg(long, default_value = "10,30,50")]
    horizon: String,
    /// Iterations of the cold solve.
    #[arg(long, default_value_t = 200)]
    cold_iters: u32,
    /// Residual tolerance of the warm closed-loop solve.
    #[arg(long, default_value_t = 2.5e-2)]
    warm_eps: f64,
    /// Iteration cap of the warm solve.
    #[arg(long, default_value_t = 200)]
    warm_max_iter: u32,
    /// ADMM penalty rho.
    #[arg(long, default_value_t = 3.0)]
    rho: f64,
    /// Factor on the cost-based input scaling (1.0 = reference pi^n MPC).
    #[arg(long, default_value_t = 0.05)]
    input_scale: f64,
    /// Over-relaxation alpha in (0, 2) of both solves (1.0 = none).
    #[arg(long, default_value_t = 1.0)]
    relaxation: f64,
    /// Residual-balancing rho per env in both solves.
    #[arg(long)]
    adaptive_rho: bool,
    /// How the x-bar step applies H_k in both solves.
    #[arg(long, value_enum, default_value = "low-rank")]
    state_step: StepFormArg,
    /// How the delta-u step applies M_k in both solves.
    #[arg(long, value_enum, default_value = "dense")]
    input_step: StepFormArg,
    /// Active-set polish rounds of the "cold+p" case (the cold solve, then polished from its own
    /// active set) and the "polish" case (the warm solve, polished first); 0 = neither case.
    #[arg(long, default_value_t = 16)]
    polish_rounds: u32,
    /// Envs Clarabel solves per case (its time is scaled to the batch); 0 = all.
    #[arg(long, default_value_t = 64)]
    clarabel_sample: usize,
    /// Seed of the random states and commands.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Rounds of the horizon-scaling table (alternated cold solves of every horizon, per-round
    /// ratios to the smallest horizon); 0 = no table.
    #[arg(long, default_value_t = 5)]
    scaling_rounds: usize,
}

impl BenchMpcArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let envs = parse_list(&self.envs).map_err(|e| anyhow::anyhow!("--envs: {e}"))?;
        let horizons = parse_list(&self.horizon).map_err(|e| anyhow::anyhow!("--horizon: {e}"))?;
        let cfg = BenchConfig {
            envs,
            horizons,
            cold_iters: self.cold_iters,
            warm_eps: self.warm_eps,
            warm_max_iter: self.warm_max_iter,
            rho: self.rho,
            input_scale: self.input_scale,
            relaxation: self.relaxation,
            adaptive_rho: self.adaptive_rho,
            state_step: self.state_step.into(),
            input_step: self.input_step.into(),
            polish_rounds: self.polish_rounds,
            clarabel_sample: self.clarabel_sample,
            seed: self.seed,
            scaling_rounds: self.scaling_rounds,
        };
        println!(
            "pi^n MPC (f32, {} rayon threads) vs Clarabel sequential; centroidal QPs, box constraints",
            mpcrl_mpc::bench::threads()
        );
        println!("{}", table_header());
        run_bench(&cfg, |r| println!("{}", table_row(r)))?;
        let mut header = Some(scaling_header(&cfg));
        run_scaling(&cfg, |r| {
            if let Some(h) = header.take() {
                println!("{h}");
            }
            println!("{}", scaling_row(r));
        })?;
        Ok(ExitCode::SUCCESS)
    }
}
