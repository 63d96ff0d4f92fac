//! Accuracy after a fixed number of iterations for several ρ on the benchmark family:
//! `cargo run --release -p mpcrl-mpc --example rho_probe`.
use mpcrl_mpc::bench::random_inputs;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::{
    CentroidalParams, ClarabelSettings, MpcProblem, PiMpcSettings, PiMpcSolver, WarmStart,
    solve_clarabel_batch,
};

fn main() {
    let params = CentroidalParams::themis();
    let envs = 48;
    let problems: Vec<MpcProblem> = random_inputs(&params, envs, 0)
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let Ok(refs) = solve_clarabel_batch(&problems, &ClarabelSettings::default()) else {
        return;
    };
    for input_scale in [1.0, 0.1, 0.05] {
        let accelerate = true;
        for rho in [1.0, 3.0, 10.0] {
            for iters in [200u32] {
                let settings = PiMpcSettings {
                    rho,
                    eps: 0.0,
                    max_iter: iters,
                    accelerate,
                    input_scale,
                    ..PiMpcSettings::default()
                };
                let Ok(mut s) = PiMpcSolver::<f32>::new(settings, envs, 9, 12, 10) else {
                    return;
                };
                let Ok(sols) = s.solve(&problems, WarmStart::Cold) else {
                    return;
                };
                let mut rel: Vec<f64> = sols
                    .iter()
                    .zip(&refs)
                    .map(|(a, r)| {
                        let n: f64 = r.u[0].iter().map(|v| v * v).sum::<f64>().sqrt();
                        let d: f64 = a.u[0]
                            .iter()
                            .zip(&r.u[0])
                            .map(|(p, q)| (p - q) * (p - q))
                            .sum::<f64>()
                            .sqrt();
                        d / n.max(1.0)
                    })
                    .collect();
                rel.sort_by(f64::total_cmp);
                let com = sols
                    .iter()
                    .zip(&refs)
                    .flat_map(|(a, r)| {
                        a.x.iter()
                            .zip(&r.x)
                            .map(|(p, q)| (0..3).map(|i| (p[i] - q[i]).abs()).fold(0.0, f64::max))
                    })
                    .fold(0.0, f64::max);
                println!(
                    "accel {accelerate} rho {rho:5} iters {iters}: median rel u0 {:.2e}, CoM max {:.1} mm",
                    rel[envs / 2],
                    com * 1e3
                );
            }
        }
    }
}
