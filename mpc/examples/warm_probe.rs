//! Where the bench's warm closed-loop solve spends its time: `warm_probe [envs] [repeats]
//! [compact_below | off] [horizon] [eps] [low_rank | dense] [low_rank | dense] [rho] [input_scale]
//! [polish_rounds]`
//! (the x̄ step, then the Δu step; ρ and the input scale default to the bench's) — the bench's
//! centroidal family,
//! a converged cold solve (eps, default the bench's warm tolerance), one MPC step along the plans, then the shifted warm solve
//! timed (CPU = summed per-thread schedstat, and wall), with the iteration distribution and
//! the iterations summed over envs (the work an ideal packing would do). With
//! `WARM_PROBE_DUMP=<file>` the per-env iteration counts of the last solve are written there
//! in env order (to count what a compaction threshold costs: `scripts/compaction_sim.py`).
use mpcrl_mpc::bench::{next_problems, process_cpu_secs, random_inputs};
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::{CentroidalParams, MpcProblem, PiMpcSettings, PiMpcSolver, StepForm, WarmStart};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (envs, reps) = (arg(1, 4096), arg(2, 5));
    let compact = args.get(3).map(String::as_str) != Some("off");
    let compact_below = arg(3, PiMpcSettings::default().compact_below);
    let horizon = arg(4, 10);
    let eps: f64 = args
        .get(5)
        .and_then(|s| s.parse().ok())
        .unwrap_or(mpcrl_mpc::bench::BenchConfig::default().warm_eps);
    let params = CentroidalParams {
        horizon_steps: horizon,
        ..CentroidalParams::themis()
    };
    let mut inputs = random_inputs(&params, envs, 0);
    let problems: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let defaults = PiMpcSettings::default();
    let step = |i: usize, default| match args.get(i).map(String::as_str) {
        Some("dense") => StepForm::Dense,
        Some("low_rank") => StepForm::LowRank,
        _ => default,
    };
    let bench = mpcrl_mpc::bench::BenchConfig::default();
    let float = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let s = PiMpcSettings {
        rho: float(8, bench.rho),
        input_scale: float(9, bench.input_scale),
        eps,
        max_iter: 200,
        compact,
        compact_below,
        state_step: step(6, defaults.state_step),
        input_step: step(7, defaults.input_step),
        polish_rounds: arg(10, 0) as u32,
        ..PiMpcSettings::default()
    };
    let Ok(mut solver) = PiMpcSolver::<f32>::new(s, envs, NX, 12, horizon) else {
        return;
    };
    let Ok(first) = solver.solve(&problems, WarmStart::Cold).map(<[_]>::to_vec) else {
        return;
    };
    let next = next_problems(&params, &mut inputs, &first);
    let mut cpu = Vec::new();
    let mut wall = Vec::new();
    let mut iters: Vec<u32> = Vec::new();
    for _ in 0..reps {
        let _ = solver.solve(&problems, WarmStart::Cold);
        let (c, t) = (process_cpu_secs(), Instant::now());
        let Ok(sols) = solver.solve(&next, WarmStart::Shifted) else {
            return;
        };
        wall.push(t.elapsed().as_secs_f64());
        cpu.push(process_cpu_secs() - c);
        iters = sols.iter().map(|s| s.iterations).collect();
    }
    // WARM_PROBE_DUMP=<file>: the per-env iteration counts in env order, one per line (for
    // simulating packing policies offline)
    if let Ok(path) = std::env::var("WARM_PROBE_DUMP") {
        let text: String = iters.iter().map(|i| format!("{i}\n")).collect();
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("{path}: {e}");
        }
    }
    cpu.sort_by(f64::total_cmp);
    wall.sort_by(f64::total_cmp);
    iters.sort_unstable();
    let q = |p: f64| {
        iters
            .get(((iters.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(0)
    };
    let sum: u64 = iters.iter().map(|&i| u64::from(i)).sum();
    let at_cap = iters.iter().filter(|&&i| i >= 200).count();
    println!(
        "{envs} x {horizon} warm, rho {} scale {}, polish {}, compaction {}: CPU min {:.1} ms, wall min {:.1} ms; iterations median {} p90 {} max {}, {at_cap} at the cap, mean {:.1} ({} env-iterations)",
        s.rho,
        s.input_scale,
        s.polish_rounds,
        if compact {
            format!("below {compact_below}")
        } else {
            "off".to_string()
        },
        cpu.first().copied().unwrap_or(f64::NAN) * 1e3,
        wall.first().copied().unwrap_or(f64::NAN) * 1e3,
        q(0.5),
        q(0.9),
        q(1.0),
        sum as f64 / iters.len().max(1) as f64,
        sum
    );
}
