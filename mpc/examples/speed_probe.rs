//! Measures each speed lever in one process (CPU time of the process, best of `R` runs):
//! `cargo run --release -p mpcrl-mpc --example speed_probe -- [envs] [repeats] [p | cold]`
//! (`p`: only the planner part, `cold`: only the cold part).
//!
//! 1. cold 200 iterations, dense vs sparse kernels;
//! 2. closed-loop warm solve (shifted, eps 1e-2), with and without compaction;
//! 3. the RL env's planner (compact biped, 256 envs, warm, its tolerance) over a closed loop
//!    with model mismatch, old settings (dense, no compaction) vs the current defaults.

use mpcrl_mpc::bench::{
    advance_along_plans, errors_against, next_problems, process_cpu_secs, random_inputs,
};
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::{
    CentroidalInput, CentroidalParams, CentroidalPlanner, ClarabelSettings, MpcProblem,
    PiMpcSettings, PiMpcSolver, WarmStart, solve_clarabel_batch,
};

fn best<F: FnMut() -> f64>(r: usize, mut f: F) -> f64 {
    (0..r).map(|_| f()).fold(f64::INFINITY, f64::min)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let envs: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(4096);
    let reps: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(3);
    let only_planner = args.next().is_some_and(|a| a == "p");
    let params = CentroidalParams::themis();
    let mut inputs = random_inputs(&params, envs, 0);
    let problems: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let base = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        ..PiMpcSettings::default()
    };
    // 1. cold
    for sparse in [false, true] {
        if only_planner {
            break;
        }
        let s = PiMpcSettings {
            eps: 0.0,
            max_iter: 200,
            sparse_kernels: sparse,
            ..base
        };
        let Ok(mut solver) = PiMpcSolver::<f32>::new(s, envs, NX, 12, 10) else {
            return;
        };
        let t = best(reps, || {
            let t = process_cpu_secs();
            let _ = solver.solve(&problems, WarmStart::Cold);
            process_cpu_secs() - t
        });
        let rel = accuracy(&problems[..32.min(envs)], solver.solutions());
        println!(
            "cold 200 it, {envs} x 10, sparse {sparse}: {:.1} ms CPU; u0 rel err median {rel:.2e}",
            t * 1e3
        );
    }
    if std::env::args().nth(3).is_some_and(|a| a == "cold") {
        return;
    }
    // 2. warm closed loop
    let warm = PiMpcSettings { eps: 1e-2, ..base };
    let Ok(mut solver) = PiMpcSolver::<f32>::new(warm, envs, NX, 12, 10) else {
        return;
    };
    let Ok(first) = solver.solve(&problems, WarmStart::Cold).map(|s| s.to_vec()) else {
        return;
    };
    let next = next_problems(&params, &mut inputs, &first);
    for (compact, below) in [(false, 4), (true, 4), (true, 6), (true, 7)] {
        let _ = solver.set_settings(PiMpcSettings {
            compact,
            compact_below: below,
            ..warm
        });
        let mut its = Vec::new();
        let t = best(reps, || {
            let _ = solver.solve(&problems, WarmStart::Cold);
            let t = process_cpu_secs();
            let r = solver
                .solve(&next, WarmStart::Shifted)
                .map(|s| s.iter().map(|x| x.iterations).collect::<Vec<_>>());
            let el = process_cpu_secs() - t;
            its = r.unwrap_or_default();
            el
        });
        its.sort();
        println!(
            "warm eps 1e-2, {envs} x 10, compact {compact} below {below}: {:.1} ms CPU (iterations median {}, max {})",
            t * 1e3,
            its.get(its.len() / 2).copied().unwrap_or(0),
            its.last().copied().unwrap_or(0)
        );
        let dec: Vec<u32> = (1..10)
            .map(|d| its.get(its.len() * d / 10).copied().unwrap_or(0))
            .collect();
        println!("  iteration deciles {dec:?}");
    }
    // 3. planner in the training setting
    let bip = CentroidalParams::compact_biped();
    let old = PiMpcSettings {
        compact: false,
        sparse_kernels: false,
        rollout_states: false,
        ..bip.solver
    };
    let mut cases = vec![("before (dense, no compaction, eps 1e-2)".to_string(), old)];
    for eps in [1e-2, 3e-2] {
        cases.push((
            format!("now, eps {eps}"),
            PiMpcSettings { eps, ..bip.solver },
        ));
    }
    for (rho, scale) in [(2.0, 0.05), (5.0, 0.05), (3.0, 0.03), (3.0, 0.08)] {
        cases.push((
            format!("now, eps 3e-2, rho {rho}, input_scale {scale}"),
            PiMpcSettings {
                eps: 3e-2,
                rho,
                input_scale: scale,
                ..bip.solver
            },
        ));
    }
    for (name, solver) in cases.into_iter().take(if only_planner { 7 } else { 3 }) {
        let p = CentroidalParams {
            solver,
            ..bip.clone()
        };
        let (secs, its, capped, rel, com) = planner_loop(&p, 256, 40);
        println!(
            "planner 256 envs, {name}: {:.2} ms CPU per solve, {its:.0} mean iterations, {:.0} % at the cap; last solve vs Clarabel (32 envs): u0 rel err median {rel:.1e}, CoM median {:.2} mm",
            secs * 1e3,
            capped * 100.0,
            com * 1e3
        );
    }
}

/// Median relative u0 error of the first envs against Clarabel.
fn accuracy(problems: &[MpcProblem], sols: &[mpcrl_mpc::EnvSolution]) -> f64 {
    let Ok(exact) = solve_clarabel_batch(problems, &ClarabelSettings::default()) else {
        return f64::NAN;
    };
    let rel = sols
        .iter()
        .zip(&exact)
        .filter_map(|(a, r)| Some(errors_against(a, r)?.0))
        .collect();
    median(rel)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Closed loop of the planner: every solve, each env moves along its plan by 0.1 s (5 policy
/// steps of 0.02 s) with a 5 % momentum mismatch (the simulated robot never follows its plan exactly).
fn planner_loop(p: &CentroidalParams, envs: usize, solves: usize) -> (f64, f64, f64, f64, f64) {
    let Ok(mut planner) = CentroidalPlanner::new(p.clone(), envs) else {
        return (f64::NAN, 0.0, 0.0, 0.0, 0.0);
    };
    let mut inputs: Vec<CentroidalInput> = random_inputs(p, envs, 3);
    let mut rng = 12345u64;
    let mut uni = move || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let (mut secs, mut its, mut capped, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..solves {
        let t = process_cpu_secs();
        let Ok(plans) = planner.plan(&inputs) else {
            break;
        };
        let el = process_cpu_secs() - t;
        if k >= 5 {
            secs += el;
            for pl in plans {
                its += pl.iterations as f64;
                capped += f64::from(u8::from(pl.iterations >= p.solver.max_iter));
                n += 1.0;
            }
        }
        advance_along_plans(&p, &mut inputs, plans, 0.1, 0.05, &mut uni);
    }
    let m = (solves.saturating_sub(5)).max(1) as f64;
    // accuracy of the last solve against Clarabel on 32 envs
    let _ = planner.plan(&inputs);
    let probs: Vec<MpcProblem> = planner.last_problems().iter().take(32).cloned().collect();
    let (mut rel, mut com) = (Vec::new(), Vec::new());
    if let Ok(exact) = solve_clarabel_batch(&probs, &ClarabelSettings::default()) {
        for (pl, ex) in planner.plans().iter().zip(&exact) {
            let (Some(w), Some(u)) = (pl.foot_wrenches.first(), ex.u.first()) else {
                continue;
            };
            let ua: Vec<f64> = w.iter().flatten().map(|v| *v as f64).collect();
            let d = ua
                .iter()
                .zip(u)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt();
            let nr = u.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
            rel.push(d / nr);
            let e = pl
                .states
                .iter()
                .zip(&ex.x)
                .flat_map(|(a, b)| (0..3).map(move |i| (a[i] as f64 - b[i]).abs()))
                .fold(0.0f64, f64::max);
            com.push(e);
        }
    }
    (
        secs / m,
        its / n.max(1.0),
        capped / n.max(1.0),
        median(rel),
        median(com),
    )
}
