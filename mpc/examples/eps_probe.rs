//! Accuracy against Clarabel vs the warm-start tolerance and the cold iteration count
//! and the warm iteration cap
//! (N = 10): `cargo run --release -p mpcrl-mpc --example eps_probe -- [rho] [envs]`.
use mpcrl_mpc::bench::{BenchConfig, run_bench, table_header, table_row};

fn main() {
    let rho = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    println!("{}", table_header());
    let envs = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(512);
    for (eps, cold, warm_cap) in [
        (3e-2, 200, 200),
        (3e-2, 200, 120),
        (3e-2, 200, 80),
        (2e-2, 150, 100),
        (5e-2, 100, 60),
    ] {
        let cfg = BenchConfig {
            envs: vec![envs],
            warm_max_iter: warm_cap,
            horizons: vec![10],
            warm_eps: eps,
            cold_iters: cold,
            rho,
            ..BenchConfig::default()
        };
        println!("warm eps {eps} cap {warm_cap}, cold {cold} iterations");
        if let Err(e) = run_bench(&cfg, |r| println!("{}", table_row(r))) {
            eprintln!("error: {e}");
        }
    }
}
