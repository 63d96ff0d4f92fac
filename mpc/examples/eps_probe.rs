//! Accuracy against Clarabel vs the warm-start tolerance and the cold iteration count
//! and the warm iteration cap (N = 10):
//! `cargo run --release -p mpcrl-mpc --example eps_probe -- [rho] [envs] [eps,...]` — with a
//! list of tolerances, each is run with the cold 200 iterations and the warm cap 200, and
//! Clarabel solves every env (not the bench's 64-env sample).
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
    let list: Vec<f64> = std::env::args()
        .nth(3)
        .map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_default();
    let cases: Vec<(f64, u32, u32)> = if list.is_empty() {
        vec![
            (3e-2, 200, 200),
            (3e-2, 200, 120),
            (3e-2, 200, 80),
            (2e-2, 150, 100),
            (5e-2, 100, 60),
        ]
    } else {
        list.iter().map(|&e| (e, 200, 200)).collect()
    };
    for (eps, cold, warm_cap) in cases {
        let cfg = BenchConfig {
            envs: vec![envs],
            warm_max_iter: warm_cap,
            horizons: vec![10],
            warm_eps: eps,
            cold_iters: cold,
            rho,
            clarabel_sample: if list.is_empty() { 64 } else { 0 },
            ..BenchConfig::default()
        };
        println!("warm eps {eps} cap {warm_cap}, cold {cold} iterations");
        if let Err(e) = run_bench(&cfg, |r| println!("{}", table_row(r))) {
            eprintln!("error: {e}");
        }
    }
}
