//! `cargo bench -p mpcrl-sim --bench sim [-- ROBOT ENVS THREADS ENV_STEPS]`: the same
//! measurement as `mpcrl bench sim`, usable while the app does not build.
use std::sync::Arc;

use mpcrl_sim::bench::{BenchOptions, run_bench};
use mpcrl_sim::{SimConfig, robots};

fn list(arg: Option<&String>, default: &[usize]) -> Vec<usize> {
    arg.map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let robot = args.first().map(String::as_str).unwrap_or("biped");
    let model = Arc::new(match robot {
        "themis" => robots::themis()?,
        "biped" => robots::biped()?,
        path => mpcrl_sim::load_mjcf_file(path)?,
    });
    let envs = list(args.get(1), &[1, 64, 512]);
    let threads = list(args.get(2), &[2]);
    let env_steps = args
        .get(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(6400usize);
    let mut config = match std::env::var("MPCRL_BENCH_JOINTS").as_deref() {
        Ok("impulse") => SimConfig::default().impulse_joints(),
        _ => SimConfig::default(),
    };
    if let Some(v) = std::env::var("MPCRL_BENCH_STAB")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        config.stabilization_iterations = v;
    }
    if let Some(v) = std::env::var("MPCRL_BENCH_PGS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        config.internal_pgs_iterations = v;
    }
    println!(
        "robot {} ({} joints), solver {}:{}",
        model.name,
        model.joints.len(),
        config.solver_iterations,
        config.internal_pgs_iterations
    );
    println!(
        "{:>6} {:>7} {:>14} {:>16} {:>16}",
        "envs", "threads", "env steps/s", "CPU us/env step", "wall us/env step"
    );
    for &t in &threads {
        for &n in &envs {
            let opts = BenchOptions {
                envs: vec![n],
                threads: vec![t],
                control_steps: (env_steps / n.max(1)).max(20),
                ..BenchOptions::default()
            };
            for row in run_bench(model.clone(), &config, &opts)? {
                let cpu = row
                    .cpu_us_per_env_step
                    .map_or_else(|| "n/a".to_string(), |c| format!("{c:.1}"));
                println!(
                    "{:>6} {:>7} {:>14.1} {:>16} {:>16.1}",
                    row.envs, row.threads, row.env_steps_per_sec, cpu, row.wall_us_per_env_step
                );
            }
        }
    }
    Ok(())
}
