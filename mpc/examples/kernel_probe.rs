//! CPU time of the batched solve alone (summed per-thread schedstat, ns resolution):
//! `kernel_probe [envs] [repeats] [iterations] [horizon] [variant,...] [hands]` — cold solves
//! of the bench's centroidal family (with `hands`: the 18-input model, both hands in contact
//! 0.4 m in front of the CoM) (ρ = 3, input scale 0.05, eps 0), minimum and median CPU ms per
//! solve and per iteration. Variants (default `base`): `base` (the defaults), `dense` (sparse
//! kernels off), `dense_x` (the dense x̄ step), `low_u` (the low-rank Δu
//! step); several variants are solved in turn, one solve
//! of each per repeat, so host noise hits them alike.
use mpcrl_mpc::bench::{process_cpu_secs, random_inputs};
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::{CentroidalParams, MpcProblem, PiMpcSettings, PiMpcSolver, StepForm, WarmStart};

fn main() {
    let arg = |i: usize, d: usize| {
        std::env::args()
            .nth(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let (envs, reps, iters) = (arg(1, 1024), arg(2, 7), arg(3, 200) as u32);
    let horizon = arg(4, 10);
    let params = CentroidalParams {
        horizon_steps: horizon,
        with_hands: std::env::args().nth(6).as_deref() == Some("hands"),
        ..CentroidalParams::themis()
    };
    let nu = params.nu();
    let mut inputs = random_inputs(&params, envs, 0);
    for inp in &mut inputs {
        let (s, c) = inp.base_yaw_rad.sin_cos();
        for (hand, side) in inp.hands.iter_mut().zip([1.0f32, -1.0]) {
            let com = inp.com_world_m;
            hand.pos_world_m = [
                com[0] + 0.4 * c - 0.2 * side * s,
                com[1] + 0.4 * s + 0.2 * side * c,
                com[2],
            ];
            hand.in_contact = true;
        }
    }
    let problems: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &vec![0.0; nu]).0)
        .collect();
    let variants: Vec<String> = std::env::args()
        .nth(5)
        .unwrap_or_else(|| "base".into())
        .split(',')
        .map(str::to_owned)
        .collect();
    let mut solvers = Vec::new();
    for v in &variants {
        let s = PiMpcSettings {
            rho: 3.0,
            input_scale: 0.05,
            eps: 0.0,
            max_iter: iters,
            sparse_kernels: v != "dense",
            state_step: if v == "dense_x" {
                StepForm::Dense
            } else {
                StepForm::LowRank
            },
            input_step: if v == "low_u" {
                StepForm::LowRank
            } else {
                StepForm::Dense
            },
            ..PiMpcSettings::default()
        };
        let Ok(mut solver) = PiMpcSolver::<f32>::new(s, envs, NX, nu, horizon) else {
            return;
        };
        let _ = solver.solve(&problems, WarmStart::Cold);
        solvers.push(solver);
    }
    let mut times = vec![Vec::new(); solvers.len()];
    for _ in 0..reps {
        for (solver, t) in solvers.iter_mut().zip(&mut times) {
            let c = process_cpu_secs();
            let _ = solver.solve(&problems, WarmStart::Cold);
            t.push(process_cpu_secs() - c);
        }
    }
    for ((v, solver), mut t) in variants.iter().zip(&solvers).zip(times) {
        t.sort_by(f64::total_cmp);
        let sols = solver.solutions();
        let mean_iters =
            sols.iter().map(|s| f64::from(s.iterations)).sum::<f64>() / sols.len().max(1) as f64;
        let (min, med) = (
            t.first().copied().unwrap_or(f64::NAN),
            t.get(t.len() / 2).copied().unwrap_or(f64::NAN),
        );
        println!(
            "{v}: {envs} x {horizon} cold {iters} it (mean {mean_iters:.1}): CPU min {:.1} ms, median {:.1} ms per solve ({:.3} ms per iteration)",
            min * 1e3,
            med * 1e3,
            min * 1e3 / iters as f64
        );
    }
}
