//! Iterations to the issue-2 target accuracy, per env, on the bench's centroidal family:
//! `cargo run --release -p mpcrl-mpc --example tail_probe -- [envs] [variant ...]`.
//!
//! For each variant of the solver settings (`fixed`: the bench settings, ρ = 3, input scale
//! 0.05; `adaptive`: residual-balancing ρ; `relax=1.6`: over-relaxation α; `adaptive,relax=1.6`
//! …), cold (from zero) and warm (closed loop: converge, one MPC step, shifted warm start):
//! - the first iteration count on a grid of 10 at which an env's first input is within 5e-3
//!   (relative) and its CoM trajectory within 1 mm of Clarabel's solution (median, 90th
//!   percentile, envs not there by 300);
//! - with the residual stop (eps 3e-2, cap 200): iterations (median, 90th percentile, share at
//!   the cap) and the accuracy reached (median relative u₀ error, median CoM error).
//!
//! Environment: `TAIL_PROBE_PREP_EPS` / `TAIL_PROBE_PREP_CAP` set the stop of the solve the
//! warm start comes from (default: the variant's own), e.g. `1e-4` / `3000` to warm-start from
//! a nearly exact previous solution; `TAIL_PROBE_DUMP=1` prints, per env, the warm and cold
//! iterations to the target with the env's gait phase (rad) and command.

use mpcrl_mpc::bench::{errors_against, next_problems, random_inputs};
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::{
    CentroidalParams, ClarabelSettings, EnvSolution, MpcProblem, PiMpcSettings, PiMpcSolver,
    WarmStart, solve_clarabel_batch,
};

const GRID_MAX: u32 = 300;

fn errors(sol: &EnvSolution, r: &EnvSolution) -> (f64, f64) {
    errors_against(sol, r).unwrap_or((f64::NAN, f64::NAN))
}

fn pct(mut v: Vec<f64>, p: f64) -> f64 {
    v.retain(|x| !x.is_nan());
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v.get(i).copied().unwrap_or(f64::NAN)
}

fn variant(name: &str, base: PiMpcSettings) -> PiMpcSettings {
    let mut s = base;
    for part in name.split(',') {
        let (k, v) = part.split_once('=').unwrap_or((part, ""));
        let num = v.parse::<f64>().ok();
        match k {
            "adaptive" => s.adaptive_rho = true,
            "interval" => s.rho_adapt_interval = num.unwrap_or(25.0) as u32,
            "tol" => s.rho_adapt_tolerance = num.unwrap_or(5.0),
            "relax" => s.relaxation = num.unwrap_or(1.0),
            "rho" => s.rho = num.unwrap_or(3.0),
            "eps" => s.eps = num.unwrap_or(3e-2),
            _ => {}
        }
    }
    s
}

/// Solves `next` with `mode` for every cap on the grid (after `prepare`), returns per env the
/// first cap that meets the target.
fn grid(
    s: PiMpcSettings,
    problems: &[MpcProblem],
    refs: &[EnvSolution],
    mode: WarmStart,
    prepare: &mut dyn FnMut(&mut PiMpcSolver<f32>),
) -> Vec<f64> {
    let envs = problems.len();
    let mut first = vec![f64::NAN; envs];
    let mut k = 10;
    while k <= GRID_MAX {
        let st = PiMpcSettings {
            eps: 0.0,
            max_iter: k,
            ..s
        };
        let Ok(mut solver) = PiMpcSolver::<f32>::new(
            st,
            envs,
            NX,
            12,
            problems.first().map_or(10, |p| p.horizon_steps),
        ) else {
            return first;
        };
        prepare(&mut solver);
        let _ = solver.set_settings(st);
        let Ok(sols) = solver.solve(problems, mode) else {
            return first;
        };
        for ((f, sol), r) in first.iter_mut().zip(sols).zip(refs) {
            let (u, c) = errors(sol, r);
            if f.is_nan() && u <= 5e-3 && c <= 1e-3 {
                *f = k as f64;
            }
        }
        k += 10;
    }
    first
}

fn report(tag: &str, first: &[f64], stop: &[EnvSolution], refs: &[EnvSolution], cap: u32) {
    let missing = first.iter().filter(|f| f.is_nan()).count();
    let filled: Vec<f64> = first
        .iter()
        .map(|f| if f.is_nan() { f64::INFINITY } else { *f })
        .collect();
    let its: Vec<f64> = stop.iter().map(|s| s.iterations as f64).collect();
    let at_cap = stop.iter().filter(|s| s.iterations >= cap).count();
    let (mut ue, mut ce) = (Vec::new(), Vec::new());
    for (s, r) in stop.iter().zip(refs) {
        let (u, c) = errors(s, r);
        ue.push(u);
        ce.push(c);
    }
    println!(
        "{tag:<28} to-target med {:>4} p90 {:>4} (>{GRID_MAX}: {missing:>3}) | stop: iters med {:>4} p90 {:>4} at cap {:>5.1}% u0 med {:.1e} CoM med {:.2} mm",
        pct(filled.clone(), 0.5),
        pct(filled, 0.9),
        pct(its.clone(), 0.5),
        pct(its, 0.9),
        100.0 * at_cap as f64 / stop.len().max(1) as f64,
        pct(ue, 0.5),
        pct(ce, 0.5) * 1e3
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let envs: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(256);
    let mut names: Vec<String> = args.collect();
    if names.is_empty() {
        names.push("fixed".into());
    }
    let params = CentroidalParams::themis();
    let mut inputs = random_inputs(&params, envs, 0);
    let problems: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let cs = ClarabelSettings::default();
    let Ok(refs_cold) = solve_clarabel_batch(&problems, &cs) else {
        return;
    };
    let base = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        eps: 3e-2,
        max_iter: 200,
        ..PiMpcSettings::default()
    };
    // the warm problems come from the fixed-ρ first solve, the same for every variant
    let Ok(mut s0) = PiMpcSolver::<f32>::new(base, envs, NX, 12, 10) else {
        return;
    };
    let Ok(first) = s0
        .solve(&problems, WarmStart::Cold)
        .map(<[EnvSolution]>::to_vec)
    else {
        return;
    };
    let next = next_problems(&params, &mut inputs, &first);
    let Ok(refs_warm) = solve_clarabel_batch(&next, &cs) else {
        return;
    };
    for name in &names {
        let s = variant(name, base);
        let cold_first = grid(s, &problems, &refs_cold, WarmStart::Cold, &mut |_| {});
        let Ok(mut solver) = PiMpcSolver::<f32>::new(s, envs, NX, 12, 10) else {
            return;
        };
        let Ok(stop) = solver
            .solve(&problems, WarmStart::Cold)
            .map(<[EnvSolution]>::to_vec)
        else {
            return;
        };
        report(
            &format!("{name} cold"),
            &cold_first,
            &stop,
            &refs_cold,
            s.max_iter,
        );
        // warm: each solver first solves the cold problems with this variant's stop settings
        let prep_eps: f64 = std::env::var("TAIL_PROBE_PREP_EPS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(s.eps);
        let prep_cap: u32 = std::env::var("TAIL_PROBE_PREP_CAP")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(s.max_iter);
        let sp = PiMpcSettings {
            eps: prep_eps,
            max_iter: prep_cap,
            ..s
        };
        let mut prep = |sv: &mut PiMpcSolver<f32>| {
            let _ = sv.set_settings(sp);
            let _ = sv.solve(&problems, WarmStart::Cold);
        };
        let warm_first = grid(s, &next, &refs_warm, WarmStart::Shifted, &mut prep);
        if std::env::var("TAIL_PROBE_DUMP").is_ok() {
            for (i, f) in warm_first.iter().enumerate() {
                let inp = &inputs[i];
                let c0 = &cold_first[i];
                println!(
                    "env {i} warm {f} cold {c0} phase {:.3} cmd {:?}",
                    inp.gait_phase_rad.rem_euclid(std::f32::consts::TAU),
                    inp.command_body
                );
            }
        }
        let Ok(stop) = solver
            .solve(&next, WarmStart::Shifted)
            .map(<[EnvSolution]>::to_vec)
        else {
            return;
        };
        report(
            &format!("{name} warm"),
            &warm_first,
            &stop,
            &refs_warm,
            s.max_iter,
        );
    }
}
