//! How far the active-set polish (`mpcrl_mpc::polish`) takes the bench's warm closed-loop
//! solve: `polish_probe [envs] [max_rounds]` — the bench's centroidal family, a converged cold
//! solve, one MPC step along the plans, then for the shifted problems: the polish started from
//! the previous plan's active set (no ADMM), and from the warm ADMM iterate after k iterations;
//! per start the round distribution, the share of envs whose KKT check passed, and the
//! accuracy against Clarabel (median relative u₀ error, median and max CoM error).
use mpcrl_mpc::bench::{errors_against, next_problems, process_cpu_secs, random_inputs};
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::polish::{PolishTolerances, active_set_of, polish_batch};
use mpcrl_mpc::{
    CentroidalParams, ClarabelSettings, EnvSolution, MpcProblem, PiMpcSettings, PiMpcSolver,
    WarmStart, solve_clarabel,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (envs, max_rounds) = (arg(1, 256), arg(2, 8) as u32);
    let params = CentroidalParams::themis();
    let horizon = params.horizon_steps;
    let mut inputs = random_inputs(&params, envs, 0);
    let problems: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let bench = mpcrl_mpc::bench::BenchConfig::default();
    let settings = |max_iter: u32| PiMpcSettings {
        rho: bench.rho,
        input_scale: bench.input_scale,
        eps: bench.warm_eps,
        max_iter,
        ..PiMpcSettings::default()
    };
    let Ok(mut solver) = PiMpcSolver::<f32>::new(settings(200), envs, NX, 12, horizon) else {
        return;
    };
    let Ok(first) = solver.solve(&problems, WarmStart::Cold).map(<[_]>::to_vec) else {
        return;
    };
    let next = next_problems(&params, &mut inputs, &first);
    let check = arg(3, 256).min(envs);
    let exact: Vec<EnvSolution> = next
        .iter()
        .take(check)
        .enumerate()
        .filter_map(|(i, p)| solve_clarabel(p, i, &ClarabelSettings::default()).ok())
        .collect();
    let tol = PolishTolerances {
        primal: 1e-6,
        dual: 1e-6,
    };
    let report = |name: &str, starts: &[Vec<Vec<f64>>]| {
        let mut rounds = Vec::new();
        let mut ok = 0;
        let (mut rel, mut com) = (Vec::new(), Vec::new());
        let sets: Vec<_> = next
            .iter()
            .zip(starts)
            .map(|(p, u)| {
                let mut set = active_set_of(p, u, 1e-6);
                // POLISH_LAST=free: the last stage's guess all free (except forced inputs)
                if std::env::var("POLISH_LAST").as_deref() == Ok("free") {
                    let nu = p.nu;
                    let n = p.horizon_steps;
                    for s in &mut set[(n - 1) * nu..] {
                        if *s != mpcrl_mpc::polish::BoundState::Equal {
                            *s = mpcrl_mpc::polish::BoundState::Free;
                        }
                    }
                }
                // POLISH_LAST=landing: a last-stage input forced at the stage before (its held
                // value is that forced value) starts free
                if std::env::var("POLISH_LAST").as_deref() == Ok("landing") {
                    let (nu, n) = (p.nu, p.horizon_steps);
                    for j in 0..nu {
                        if set[(n - 2) * nu + j] == mpcrl_mpc::polish::BoundState::Equal
                            && set[(n - 1) * nu + j] != mpcrl_mpc::polish::BoundState::Equal
                        {
                            set[(n - 1) * nu + j] = mpcrl_mpc::polish::BoundState::Free;
                        }
                    }
                }
                Some(set)
            })
            .collect();
        let (c0, t0) = (process_cpu_secs(), std::time::Instant::now());
        let pols = polish_batch(&next, &sets, max_rounds, tol);
        let (cpu, wall) = (process_cpu_secs() - c0, t0.elapsed().as_secs_f64());
        // where the first guess was wrong: per stage, inputs whose final state differs
        let mut by_stage = vec![0usize; horizon];
        let mut by_rounds = vec![0usize; max_rounds as usize + 1];
        for ((p, pol), set) in next.iter().zip(&pols).zip(&sets) {
            let (Some(pol), Some(set)) = (pol, set) else {
                continue;
            };
            by_rounds[pol.rounds as usize] += 1;
            let fin = active_set_of(p, &pol.u, 1e-9);
            for (i, (a, b)) in fin.iter().zip(set).enumerate() {
                if a != b {
                    by_stage[i / p.nu] += 1;
                }
            }
        }
        println!("  wrong guesses by stage {by_stage:?}; envs by rounds {by_rounds:?}");
        for (i, pol) in pols.into_iter().enumerate() {
            let Some(pol) = pol else {
                rounds.push(u32::MAX);
                continue;
            };
            rounds.push(pol.rounds);
            if pol.optimal {
                ok += 1;
                let sol = EnvSolution {
                    u: pol.u,
                    x: pol.x,
                    ..EnvSolution::default()
                };
                if let Some((r, c)) = exact.get(i).and_then(|ex| errors_against(&sol, ex)) {
                    rel.push(r);
                    com.push(c);
                }
            }
        }
        rounds.sort_unstable();
        rel.sort_by(f64::total_cmp);
        com.sort_by(f64::total_cmp);
        let q = |v: &[u32], p: f64| v.get(((v.len() as f64 - 1.0) * p) as usize).copied();
        let mean = rounds.iter().map(|&r| f64::from(r.min(99))).sum::<f64>() / rounds.len() as f64;
        println!(
            "{name}: polish CPU {:.1} ms wall {:.1} ms; optimal {ok}/{}; rounds median {:?} p90 {:?} max {:?} mean {mean:.2}; u0 rel median {:.1e}; CoM median {:.4} mm max {:.4} mm",
            cpu * 1e3,
            wall * 1e3,
            rounds.len(),
            q(&rounds, 0.5),
            q(&rounds, 0.9),
            q(&rounds, 1.0),
            rel.get(rel.len() / 2).copied().unwrap_or(f64::NAN),
            com.get(com.len() / 2).copied().unwrap_or(f64::NAN) * 1e3,
            com.last().copied().unwrap_or(f64::NAN) * 1e3,
        );
    };
    // the previous plan shifted by one stage, the last input held
    let shifted: Vec<Vec<Vec<f64>>> = first
        .iter()
        .map(|s| {
            let mut u: Vec<Vec<f64>> = s.u.iter().skip(1).cloned().collect();
            if let Some(l) = u.last().cloned() {
                u.push(l);
            }
            u
        })
        .collect();
    report("previous plan shifted", &shifted);
    if std::env::var("POLISH_ONLY").is_ok() {
        for _ in 0..5 {
            report("previous plan shifted", &shifted);
        }
        return;
    }
    for k in [1u32, 3, 5, 10, 20, 40] {
        // the stored warm start is the converged cold solve; then k warm iterations
        if solver.set_settings(settings(200)).is_err()
            || solver.solve(&problems, WarmStart::Cold).is_err()
            || solver.set_settings(settings(k)).is_err()
        {
            return;
        }
        let Ok(w) = solver.solve(&next, WarmStart::Shifted) else {
            return;
        };
        let w: Vec<Vec<Vec<f64>>> = w.iter().map(|e| e.u.clone()).collect();
        report(&format!("warm ADMM after {k}"), &w);
    }
}
