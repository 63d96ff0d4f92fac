//! Accuracy against Clarabel vs the warm-start tolerance and the cold iteration count
//! (512 envs × N = 10): `cargo run --release -p mpcrl-mpc --example eps_probe -- [rho]`.
use mpcrl_mpc::bench::{BenchConfig, run_bench, table_header, table_row};

fn main() {
    let rho = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    println!("{}", table_header());
    for (eps, cold) in [(1e-2, 200), (2e-2, 150), (3e-2, 100), (5e-2, 70)] {
        let cfg = BenchConfig {
            envs: vec![512],
            horizons: vec![10],
            warm_eps: eps,
            cold_iters: cold,
            rho,
            ..BenchConfig::default()
        };
        println!("warm eps {eps}, cold {cold} iterations");
        if let Err(e) = run_bench(&cfg, |r| println!("{}", table_row(r))) {
            eprintln!("error: {e}");
        }
    }
}
