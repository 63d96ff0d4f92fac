//! Times setup vs iterations: `cargo run --release -p mpcrl-mpc --example iter_probe`.
use mpcrl_mpc::bench::random_inputs;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::{CentroidalParams, MpcProblem, PiMpcSettings, PiMpcSolver, WarmStart};
use std::time::Instant;

fn main() {
    let envs = 512;
    let params = CentroidalParams::themis();
    let problems: Vec<MpcProblem> = random_inputs(&params, envs, 1)
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    for it in [1u32, 2, 11, 51, 201, 401] {
        let settings = PiMpcSettings {
            eps: 0.0,
            max_iter: it,
            ..PiMpcSettings::default()
        };
        let Ok(mut s) = PiMpcSolver::<f32>::new(settings, envs, 9, 12, 10) else {
            return;
        };
        let t = Instant::now();
        let _ = s.solve(&problems, WarmStart::Cold);
        println!("{it} iters: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    }
}
