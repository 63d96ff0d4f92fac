//! `mpcrl bench sim`: env steps per second of the batched rapier simulation.
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use mpcrl_sim::bench::{BenchOptions, run_bench};
use mpcrl_sim::{JointRepresentation, SimConfig, robots};

/// Arguments of `mpcrl bench sim`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Robot: `biped`, `themis`, or a path to an MJCF file.
    #[arg(long, default_value = "biped")]
    pub robot: String,
    /// Comma-separated env counts.
    #[arg(long, value_delimiter = ',', default_value = "1,64,512")]
    pub envs: Vec<usize>,
    /// Comma-separated rayon thread counts (each env count runs with each).
    #[arg(long, value_delimiter = ',', default_value = "2")]
    pub threads: Vec<usize>,
    /// Total env steps per measurement (control rate); divided by the env count, at least 20
    /// control steps.
    #[arg(long, default_value_t = 6400)]
    pub env_steps: usize,
    /// Joint representation: `multibody` (the default: 1 solver iteration, 2 internal PGS
    /// iterations) or `impulse` (4 × 4, warm-started joints).
    #[arg(long, default_value = "multibody", value_parser = parse_joints)]
    pub joints: JointRepresentation,
    /// rapier solver iterations [default: the representation's].
    #[arg(long)]
    pub solver_iterations: Option<usize>,
    /// rapier internal PGS iterations [default: the representation's].
    #[arg(long)]
    pub pgs_iterations: Option<usize>,
    /// Physics step [s] (default 0.005 = 200 Hz; the biped tasks use 0.01).
    #[arg(long)]
    pub physics_dt_secs: Option<f32>,
    /// Physics steps per control step (default 4; the biped tasks use 2).
    #[arg(long)]
    pub decimation: Option<u32>,
}

fn parse_joints(s: &str) -> Result<JointRepresentation, String> {
    match s {
        "multibody" => Ok(JointRepresentation::Multibody),
        "impulse" => Ok(JointRepresentation::Impulse),
        other => Err(format!(
            "unknown joint representation `{other}` (expected `multibody` or `impulse`)"
        )),
    }
}

impl BenchSimArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let model = match self.robot.as_str() {
            "biped" => robots::biped()?,
            "themis" => robots::themis()?,
            path => mpcrl_sim::load_mjcf_file(path)
                .with_context(|| format!("loading robot MJCF {path}"))?,
        };
        let model = Arc::new(model);
        let mut config = match self.joints {
            JointRepresentation::Multibody => SimConfig::default(),
            JointRepresentation::Impulse => SimConfig::default().impulse_joints(),
        };
        if let Some(n) = self.solver_iterations {
            config.solver_iterations = n;
        }
        if let Some(n) = self.pgs_iterations {
            config.internal_pgs_iterations = n;
        }
        if let Some(dt) = self.physics_dt_secs {
            anyhow::ensure!(
                dt.is_finite() && dt > 0.0 && dt <= 0.05,
                "--physics-dt-secs {dt}: expected a step in (0, 0.05] s"
            );
            config.physics_dt_secs = dt;
        }
        if let Some(d) = self.decimation {
            anyhow::ensure!(d >= 1, "--decimation {d}: expected at least 1");
            config.decimation = d;
        }
        println!(
            "robot {} ({} joints, {:.2} kg), physics dt {} s x decimation {}, {:?} joints, solver {}:{}{}",
            model.name,
            model.joints.len(),
            model.total_mass_kg(),
            config.physics_dt_secs,
            config.decimation,
            config.joint_representation,
            config.solver_iterations,
            config.internal_pgs_iterations,
            if config.warmstart_joints { ":w" } else { "" }
        );
        println!(
            "{:>6} {:>7} {:>14} {:>16} {:>16} {:>14}",
            "envs",
            "threads",
            "env steps/s",
            "CPU us/env step",
            "wall us/env step",
            "max |qd| rad/s"
        );
        for &threads in &self.threads {
            for &n in &self.envs {
                let opts = BenchOptions {
                    envs: vec![n],
                    threads: vec![threads],
                    control_steps: (self.env_steps / n.max(1)).max(20),
                    ..BenchOptions::default()
                };
                for row in run_bench(model.clone(), &config, &opts)? {
                    let cpu = row
                        .cpu_us_per_env_step
                        .map_or_else(|| "n/a".to_string(), |c| format!("{c:.1}"));
                    println!(
                        "{:>6} {:>7} {:>14.1} {:>16} {:>16.1} {:>14.1}",
                        row.envs,
                        row.threads,
                        row.env_steps_per_sec,
                        cpu,
                        row.wall_us_per_env_step,
                        row.max_joint_speed_radps
                    );
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}
