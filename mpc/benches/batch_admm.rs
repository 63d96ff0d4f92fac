//! Hot path: one batched π^n MPC solve (f32, 200 iterations, cold) of centroidal QPs.
//! `cargo bench -p mpcrl-mpc`; prints the median of several runs.
use std::time::Instant;

use mpcrl_mpc::bench::random_inputs;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::{CentroidalParams, MpcProblem, PiMpcSettings, PiMpcSolver, WarmStart};

fn main() {
    for (envs, n) in [(512usize, 10usize), (4096, 10), (512, 50)] {
        let params = CentroidalParams {
            horizon_steps: n,
            ..CentroidalParams::themis()
        };
        let problems: Vec<MpcProblem> = random_inputs(&params, envs, 1)
            .iter()
            .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
            .collect();
        let settings = PiMpcSettings {
            eps: 0.0,
            max_iter: 200,
            ..PiMpcSettings::default()
        };
        let Ok(mut solver) = PiMpcSolver::<f32>::new(settings, envs, 9, 12, n) else {
            return;
        };
        let mut times = Vec::new();
        for _ in 0..5 {
            let t = Instant::now();
            if solver.solve(&problems, WarmStart::Cold).is_err() {
                return;
            }
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let med = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "pimpc f32 cold 200 it: envs {envs:5} N {n:3}: median {:8.2} ms",
            med * 1e3
        );
    }
}
