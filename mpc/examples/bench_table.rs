//! The `mpcrl bench mpc` table without the app: `cargo run --release -p mpcrl-mpc --example
//! bench_table -- <envs,...> <horizons,...> [rho] [input_scale] [warm_eps] [dense|low_rank] [dense|low_rank]`
//! (the x̄ step, then the Δu step).
use mpcrl_mpc::StepForm;
use mpcrl_mpc::bench::{BenchConfig, run_bench, table_header, table_row};

fn list(arg: Option<String>, default: &[usize]) -> Vec<usize> {
    arg.map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

fn main() {
    let mut args = std::env::args().skip(1);
    let envs = list(args.next(), &[1, 64, 512, 4096]);
    let horizons = list(args.next(), &[10, 30, 50]);
    let rho = args.next().and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let input_scale = args.next().and_then(|s| s.parse().ok()).unwrap_or(0.05);
    let defaults = BenchConfig::default();
    let warm_eps = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(defaults.warm_eps);
    let mut step = |default| match args.next().as_deref() {
        Some("dense") => StepForm::Dense,
        Some("low_rank") => StepForm::LowRank,
        _ => default,
    };
    let state_step = step(defaults.state_step);
    let input_step = step(defaults.input_step);
    let cfg = BenchConfig {
        state_step,
        input_step,
        envs,
        horizons,
        rho,
        input_scale,
        warm_eps,
        ..defaults
    };
    println!("{} rayon threads", mpcrl_mpc::bench::threads());
    println!("{}", table_header());
    if let Err(e) = run_bench(&cfg, |r| println!("{}", table_row(r))) {
        eprintln!("error: {e}");
    }
}
