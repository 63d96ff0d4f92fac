//! The active-set polish (`mpcrl_mpc::polish`) against Clarabel, and inside the π^n MPC solver.
mod common;
use common::*;
use mpcrl_mpc::polish::{
    BoundState, MAX_UPDATES, PolishTolerances, active_set_of, polish, polish_batch,
};
use mpcrl_mpc::*;

/// Clarabel at a tighter tolerance than its default, so that its distance to the exact optimum
/// (interior points approach active bounds from the inside) is well below the comparison's.
fn clarabel(p: &MpcProblem) -> EnvSolution {
    let settings = ClarabelSettings {
        tol: 1e-11,
        ..ClarabelSettings::default()
    };
    solve_clarabel(p, 0, &settings).unwrap()
}

fn rel_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let scale = b.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
    max_abs_diff(a, b) / scale
}

const TOL: PolishTolerances = PolishTolerances {
    primal: 1e-9,
    dual: 1e-9,
};

/// Agreement with Clarabel at tolerance 1e-11, relative to the largest input (at its default
/// 1e-8 Clarabel's inputs sit up to 2.5e-5 away, approaching active bounds from the inside).
const CLARABEL_AGREE: f64 = 1e-6;

/// From an all-free guess the primal-dual active-set iteration finds the optimum of random
/// box-constrained LTV problems (boxes active part of the time), equal to Clarabel's.
#[test]
fn polish_from_an_all_free_guess_matches_clarabel_on_random_ltv() {
    let mut rng = Rng(11);
    let probs: Vec<MpcProblem> = (0..12).map(|_| random_ltv(&mut rng, 4, 3, 8)).collect();
    let starts: Vec<_> = probs
        .iter()
        .map(|p| Some(vec![BoundState::Free; p.horizon_steps * p.nu]))
        .collect();
    let out = polish_batch(&probs, &starts, 50, TOL);
    let mut active = 0;
    for (p, o) in probs.iter().zip(&out) {
        let o = o.as_ref().expect("polished");
        assert!(o.optimal, "KKT not reached in {} rounds", o.rounds);
        let r = clarabel(p);
        assert!(
            rel_diff(&o.u, &r.u) < CLARABEL_AGREE,
            "u {}",
            rel_diff(&o.u, &r.u)
        );
        assert!(
            rel_diff(&o.x, &r.x) < CLARABEL_AGREE,
            "x {}",
            rel_diff(&o.x, &r.x)
        );
        active +=
            o.u.iter()
                .flatten()
                .filter(|v| v.abs() >= 0.5 - 1e-9)
                .count();
        assert!(o.u.iter().flatten().all(|v| v.abs() <= 0.5 + 1e-9));
    }
    assert!(
        active > 20,
        "the boxes must be active somewhere ({active} inputs at a bound)"
    );
}

/// Centroidal problems (swing feet forced to zero, friction and CoP boxes), guessed from a cold
/// f32 ADMM solve at its 200-iteration setting: exact against Clarabel within a few rounds.
#[test]
fn polish_of_a_cold_admm_guess_matches_clarabel_on_centroidal_problems() {
    let probs = centroidal_batch(5, 10);
    let cold = PiMpcSettings {
        eps: 0.0,
        ..CentroidalParams::themis().solver
    };
    let mut s = PiMpcSolver::<f32>::new(cold, probs.len(), 9, 12, 10).unwrap();
    let admm = s.solve(&probs, WarmStart::Cold).unwrap().to_vec();
    let starts: Vec<_> = probs
        .iter()
        .zip(&admm)
        .map(|(p, a)| Some(active_set_of(p, &a.u, 1e-5)))
        .collect();
    // swing feet are forced to zero: part of every guess is `Equal`
    assert!(
        starts[0]
            .as_ref()
            .unwrap()
            .iter()
            .any(|s| *s == BoundState::Equal)
    );
    let tol = PolishTolerances {
        primal: 1e-6,
        dual: 1e-6,
    };
    let out = polish_batch(&probs, &starts, 8, tol);
    for (p, o) in probs.iter().zip(&out) {
        let o = o.as_ref().expect("polished");
        assert!(o.optimal, "{} rounds", o.rounds);
        let r = clarabel(p);
        assert!(
            rel_diff(&o.u, &r.u) < CLARABEL_AGREE,
            "u {}",
            rel_diff(&o.u, &r.u)
        );
        // CoM within 10 µm
        let com =
            o.x.iter()
                .zip(&r.x)
                .flat_map(|(a, b)| (0..3).map(move |i| (a[i] - b[i]).abs()))
                .fold(0.0, f64::max);
        assert!(com < 1e-5, "CoM {com}");
    }
}

/// A one-round polish from a wrong guess reports `optimal = false` (its KKT check fails); and
/// the batched result of an env equals the env polished alone, bit for bit.
#[test]
fn wrong_guess_is_not_reported_optimal_and_batch_equals_alone() {
    let mut rng = Rng(3);
    let probs: Vec<MpcProblem> = (0..11).map(|_| random_ltv(&mut rng, 3, 2, 6)).collect();
    // every input fixed at its lower bound is wrong somewhere (Clarabel's optimum is not)
    let lower = |p: &MpcProblem| vec![BoundState::Lower; p.horizon_steps * p.nu];
    let one = polish(&probs[0], &lower(&probs[0]), 1, TOL).unwrap();
    assert!(!one.optimal);
    assert_eq!(one.rounds, 1);
    let starts: Vec<_> = probs.iter().map(|p| Some(lower(p))).collect();
    let all = polish_batch(&probs, &starts, 30, TOL);
    for (i, p) in probs.iter().enumerate() {
        let alone = polish(p, &lower(p), 30, TOL).unwrap();
        let b = all[i].as_ref().unwrap();
        assert_eq!(alone.rounds, b.rounds);
        let bits = |v: &[Vec<f64>]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&alone.u), bits(&b.u), "env {i}");
        assert!(b.optimal);
        assert!(rel_diff(&b.u, &clarabel(p).u) < CLARABEL_AGREE);
    }
}

/// Rounds after the first are low-rank updates from the first round's factors: from the exact
/// active set with a few inputs flipped, the polish needs more than one round and ends at
/// Clarabel's optimum, equal (to 1e-10) to a fresh factorization at the final active set.
#[test]
fn low_rank_rounds_equal_a_fresh_factorization() {
    let mut rng = Rng(29);
    let mut updated = 0;
    for case in 0..10 {
        let p = random_ltv(&mut rng, 4, 3, 8);
        let exact = clarabel(&p);
        let mut guess = active_set_of(&p, &exact.u, 1e-7);
        // flip 1–3 inputs: free ↔ fixed at the bound nearest to Clarabel's value
        for f in 0..=(case % 3) {
            let i = (case * 7 + f * 5) % guess.len();
            let v = exact.u[i / p.nu][i % p.nu];
            guess[i] = match guess[i] {
                BoundState::Free if v < 0.0 => BoundState::Lower,
                BoundState::Free => BoundState::Upper,
                _ => BoundState::Free,
            };
        }
        let o = polish(&p, &guess, 20, TOL).expect("polished");
        assert!(o.optimal, "case {case}: {} rounds", o.rounds);
        updated += usize::from(o.rounds > 1);
        assert!(rel_diff(&o.u, &exact.u) < CLARABEL_AGREE, "case {case}");
        // one factorization at the final set: the same solution
        let fresh = polish(&p, &active_set_of(&p, &o.u, 1e-9), 1, TOL).expect("polished");
        assert!(fresh.optimal && fresh.rounds == 1, "case {case}");
        assert!(
            rel_diff(&o.u, &fresh.u) < 1e-10,
            "case {case}: u {}",
            rel_diff(&o.u, &fresh.u)
        );
        assert!(
            rel_diff(&o.x, &fresh.x) < 1e-10,
            "case {case}: x {}",
            rel_diff(&o.x, &fresh.x)
        );
    }
    assert!(
        updated >= 8,
        "only {updated} of 10 cases needed an update round"
    );
}

/// A guess more than `MAX_UPDATES` inputs away from the optimum is factored anew rather than
/// updated: the result is still Clarabel's.
#[test]
fn far_guess_is_factored_anew_and_matches_clarabel() {
    let mut rng = Rng(31);
    for case in 0..4 {
        let p = random_ltv(&mut rng, 4, 4, 12);
        let guess = vec![BoundState::Upper; p.horizon_steps * p.nu];
        let o = polish(&p, &guess, 50, TOL).expect("polished");
        assert!(o.optimal, "case {case}: {} rounds", o.rounds);
        let exact = clarabel(&p);
        let wrong = active_set_of(&p, &exact.u, 1e-7)
            .iter()
            .zip(&guess)
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            wrong > MAX_UPDATES,
            "case {case}: the guess is only {wrong} inputs away"
        );
        assert!(rel_diff(&o.u, &exact.u) < CLARABEL_AGREE, "case {case}");
        assert!(rel_diff(&o.x, &exact.x) < CLARABEL_AGREE, "case {case}");
    }
}

/// The bench's centroidal family: `envs` random inputs (seed) and their first problems.
fn closed_loop_start(
    params: &CentroidalParams,
    envs: usize,
    seed: u64,
) -> (Vec<CentroidalInput>, Vec<MpcProblem>) {
    let inputs = mpcrl_mpc::bench::random_inputs(params, envs, seed);
    let probs = inputs
        .iter()
        .map(|i| mpcrl_mpc::centroidal::build_centroidal_problem(params, i, &[0.0; 12]).0)
        .collect();
    (inputs, probs)
}

/// The bench's closed loop (1024 envs): with single-input rounds after the fourth (against
/// the PDAS iteration's cycles), every env reaches the KKT conditions within 16 rounds, and
/// the envs that needed the most rounds have Clarabel's solution.
#[test]
fn every_env_of_the_bench_closed_loop_is_polished_within_16_rounds() {
    let params = CentroidalParams::themis();
    let bench = mpcrl_mpc::bench::BenchConfig::default();
    let envs = 1024;
    let (mut inputs, probs) = closed_loop_start(&params, envs, 0);
    let s = PiMpcSettings {
        rho: bench.rho,
        input_scale: bench.input_scale,
        eps: bench.warm_eps,
        max_iter: 200,
        polish_rounds: 16,
        ..PiMpcSettings::default()
    };
    let mut solver = PiMpcSolver::<f32>::new(s, envs, 9, 12, params.horizon_steps).unwrap();
    let first = solver.solve(&probs, WarmStart::Cold).unwrap().to_vec();
    let next = mpcrl_mpc::bench::next_problems(&params, &mut inputs, &first);
    let sols = solver.solve(&next, WarmStart::Shifted).unwrap().to_vec();
    let unpolished = sols.iter().filter(|s| s.polish_rounds == 0).count();
    assert_eq!(unpolished, 0, "{unpolished} of {envs} envs left to ADMM");
    assert!(sols.iter().all(|s| s.iterations == 0));
    let mut by_rounds: Vec<usize> = (0..envs).collect();
    by_rounds.sort_by_key(|&i| std::cmp::Reverse(sols[i].polish_rounds));
    assert!(
        sols[by_rounds[0]].polish_rounds > 4,
        "no env needed single-input rounds"
    );
    for &i in by_rounds.iter().take(6) {
        let r = clarabel(&next[i]);
        assert!(
            rel_diff(&sols[i].u, &r.u) < CLARABEL_AGREE,
            "env {i} ({} rounds): u {}",
            sols[i].polish_rounds,
            rel_diff(&sols[i].u, &r.u)
        );
    }
}

/// Cones are not boxes: such problems are not polished.
#[test]
fn problems_with_cones_are_not_polished() {
    let mut p = centroidal_batch(1, 1).remove(0);
    p.cones = Some(FrictionCones {
        kind: ConeKind::SecondOrder,
        groups: vec![ConeGroup {
            first_input: 0,
            mu: 0.7,
        }],
    });
    let guess = vec![BoundState::Free; p.horizon_steps * p.nu];
    assert!(polish(&p, &guess, 5, TOL).is_none());
}

fn settings(polish_rounds: u32) -> PiMpcSettings {
    PiMpcSettings {
        polish_rounds,
        ..CentroidalParams::themis().solver
    }
}

/// In the solver: a closed-loop re-plan (one MPC step along the plans, shifted warm start) is
/// solved by the polish for almost every env, with 0 ADMM iterations, the exact solution, and
/// bit-identical results for 1 and 2 threads and for an env solved alone.
#[test]
fn solver_polishes_the_warm_closed_loop_exactly() {
    let params = CentroidalParams::themis();
    let envs = 24;
    let (mut inputs, probs) = closed_loop_start(&params, envs, 4);
    let solve_pair = |threads: usize, probs: &[MpcProblem], inputs: &mut Vec<CentroidalInput>| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = PiMpcSolver::<f32>::new(settings(8), probs.len(), 9, 12, 10).unwrap();
            let first = s.solve(probs, WarmStart::Cold).unwrap().to_vec();
            // polish is off for a cold solve
            assert!(
                first
                    .iter()
                    .all(|f| f.polish_rounds == 0 && f.iterations > 0)
            );
            let next = mpcrl_mpc::bench::next_problems(&params, inputs, &first);
            let sols = s.solve(&next, WarmStart::Shifted).unwrap().to_vec();
            (next, sols)
        })
    };
    let mut inputs2 = inputs.clone();
    let (next, one) = solve_pair(1, &probs, &mut inputs);
    let (_, two) = solve_pair(2, &probs, &mut inputs2);
    let polished = one.iter().filter(|s| s.polish_rounds > 0).count();
    assert!(polished * 10 >= envs * 9, "{polished} of {envs} polished");
    for (i, (a, b)) in one.iter().zip(&two).enumerate() {
        assert_eq!(solution_bits(a), solution_bits(b), "env {i}");
        let r = clarabel(&next[i]);
        if a.polish_rounds > 0 {
            assert_eq!((a.status, a.iterations), (SolveStatus::Solved, 0));
            assert!(
                rel_diff(&a.u, &r.u) < CLARABEL_AGREE,
                "env {i}: {}",
                rel_diff(&a.u, &r.u)
            );
        } else {
            assert!(a.iterations > 0);
        }
    }
    // env 5 alone: the same bits as inside the batch
    let mut s = PiMpcSolver::<f32>::new(settings(8), 1, 9, 12, 10).unwrap();
    s.solve(&probs[5..6], WarmStart::Cold).unwrap();
    let alone = s.solve(&next[5..6], WarmStart::Shifted).unwrap()[0].clone();
    assert_eq!(solution_bits(&alone), solution_bits(&one[5]));
}

/// NaN in one env's problem: that env reports a numerical error, the others are polished.
#[test]
fn nan_env_is_isolated_from_the_polish() {
    let probs = centroidal_batch(8, 16);
    let mut s = PiMpcSolver::<f32>::new(settings(8), 16, 9, 12, 10).unwrap();
    s.solve(&probs, WarmStart::Cold).unwrap();
    let mut bad = probs.clone();
    bad[3].x0[2] = f64::NAN;
    let sols = s.solve(&bad, WarmStart::Unshifted).unwrap().to_vec();
    assert_eq!(sols[3].status, SolveStatus::NumericalError);
    assert!(sols[3].u.iter().flatten().all(|v| v.is_nan()));
    for (i, sol) in sols.iter().enumerate().filter(|(i, _)| *i != 3) {
        assert_ne!(sol.status, SolveStatus::NumericalError, "env {i}");
        if sol.polish_rounds > 0 {
            let d = rel_diff(&sol.u, &clarabel(&probs[i]).u);
            assert!(d < CLARABEL_AGREE, "env {i}: {d}");
        }
    }
    assert!(sols.iter().filter(|s| s.polish_rounds > 0).count() >= 13);
    // reset: no previous plan, so no polish (ADMM from zero)
    s.reset_all();
    let again = s.solve(&probs, WarmStart::Unshifted).unwrap();
    assert!(
        again
            .iter()
            .all(|s| s.polish_rounds == 0 && s.iterations > 0)
    );
}

#[test]
fn polish_rounds_out_of_range_is_a_config_error() {
    let err = PiMpcSolver::<f32>::new(settings(5000), 1, 9, 12, 10).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("polish_rounds"), "{msg}");
}

fn cold_settings(max_iter: u32, final_polish_rounds: u32) -> PiMpcSettings {
    PiMpcSettings {
        eps: 0.0,
        max_iter,
        final_polish_rounds,
        ..CentroidalParams::themis().solver
    }
}

/// The polish after a cold 200-iteration solve: the envs it solves get Clarabel's solution
/// (where ADMM alone is ≈ 1e-3 away), keep their ADMM iteration counts, and the envs it does
/// not solve keep their ADMM solution bit for bit; 1 and 2 threads give the same bits; and the
/// next warm-started solve is that of a solver without the polish (the ADMM iterate stays the
/// warm start).
#[test]
fn final_polish_makes_cold_solves_exact_and_keeps_the_admm_warm_start() {
    let probs = centroidal_batch(11, 20);
    let run = |threads: usize, rounds: u32| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = PiMpcSolver::<f32>::new(cold_settings(200, rounds), 20, 9, 12, 10).unwrap();
            let cold = s.solve(&probs, WarmStart::Cold).unwrap().to_vec();
            s.set_settings(cold_settings(200, 0)).unwrap();
            let warm = s.solve(&probs, WarmStart::Unshifted).unwrap().to_vec();
            (cold, warm)
        })
    };
    let (admm, admm_warm) = run(2, 0);
    let (one, one_warm) = run(1, 16);
    let (two, two_warm) = run(2, 16);
    let mut polished = 0;
    let mut admm_far = 0;
    let mut diffs = Vec::new();
    for i in 0..probs.len() {
        assert_eq!(solution_bits(&one[i]), solution_bits(&two[i]), "env {i}");
        assert_eq!(
            solution_bits(&one_warm[i]),
            solution_bits(&admm_warm[i]),
            "env {i}"
        );
        assert_eq!(
            solution_bits(&two_warm[i]),
            solution_bits(&admm_warm[i]),
            "env {i}"
        );
        assert_eq!(one_warm[i].polish_rounds, 0);
        assert_eq!(one[i].iterations, admm[i].iterations, "env {i}");
        let r = clarabel(&probs[i]);
        if rel_diff(&admm[i].u, &r.u) > 100.0 * CLARABEL_AGREE {
            admm_far += 1;
        }
        if one[i].polish_rounds > 0 {
            polished += 1;
            assert_eq!(one[i].status, SolveStatus::Solved);
            assert_eq!(one[i].residual, 0.0);
            let d = rel_diff(&one[i].u, &r.u);
            // the solver's KKT tolerance (1e-6 cost units per input unit, `POLISH_TOL`) accepts
            // a bound whose multiplier is that close to zero: such an env can sit a little
            // further from Clarabel than the polish tests' 1e-6
            assert!(d < 20.0 * CLARABEL_AGREE, "env {i}: u {d}");
            diffs.push(d);
            let com = one[i]
                .x
                .iter()
                .zip(&r.x)
                .flat_map(|(a, b)| (0..3).map(move |j| (a[j] - b[j]).abs()))
                .fold(0.0, f64::max);
            assert!(com < 1e-5, "env {i}: CoM {com}");
        } else {
            assert_eq!(solution_bits(&one[i]), solution_bits(&admm[i]), "env {i}");
        }
    }
    assert!(polished >= 18, "{polished} of 20 polished");
    diffs.sort_by(f64::total_cmp);
    let median = diffs[diffs.len() / 2];
    assert!(
        median < CLARABEL_AGREE,
        "median u difference {median}: {diffs:?}"
    );
    // ADMM alone is not that close: the polish is what makes the solutions exact
    assert!(
        admm_far >= 18,
        "{admm_far} of 20 ADMM solutions far from Clarabel"
    );
}

/// After 3 ADMM iterations the active-set guess is poor: with one polish round the envs whose
/// KKT check fails keep their ADMM solutions, the ones it solves are exact; a NaN env stays a
/// numerical error with NaN outputs.
#[test]
fn final_polish_keeps_admm_where_it_fails_and_skips_nan_envs() {
    let mut probs = centroidal_batch(12, 16);
    probs[6].x0[1] = f64::NAN;
    let solve = |rounds: u32| {
        let mut s = PiMpcSolver::<f32>::new(cold_settings(3, rounds), 16, 9, 12, 10).unwrap();
        s.solve(&probs, WarmStart::Cold).unwrap().to_vec()
    };
    let (admm, pol) = (solve(0), solve(1));
    assert_eq!(pol[6].status, SolveStatus::NumericalError);
    assert!(pol[6].u.iter().flatten().all(|v| v.is_nan()));
    let mut kept = 0;
    for i in (0..16).filter(|&i| i != 6) {
        if pol[i].polish_rounds > 0 {
            let d = rel_diff(&pol[i].u, &clarabel(&probs[i]).u);
            assert!(d < CLARABEL_AGREE, "env {i}: {d}");
        } else {
            kept += 1;
            assert_eq!(solution_bits(&pol[i]), solution_bits(&admm[i]), "env {i}");
            assert_eq!(pol[i].status, SolveStatus::MaxIterations, "env {i}");
        }
    }
    assert!(
        kept >= 1,
        "some env needs more than one round from a 3-iteration guess"
    );
}

#[test]
fn final_polish_rounds_out_of_range_is_a_config_error() {
    let err = PiMpcSolver::<f32>::new(cold_settings(200, 1001), 1, 9, 12, 10).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("final_polish_rounds"), "{msg}");
}

/// `mpcrl bench mpc`'s cases: "cold+p" is the cold solve (same ADMM iterations) made exact by
/// the final polish, checked against Clarabel inside the bench; polish rounds 0 drop both
/// polish cases.
#[test]
fn bench_reports_the_polished_cold_case_against_clarabel() {
    use mpcrl_mpc::bench::{BenchConfig, run_bench};
    let cfg = BenchConfig {
        envs: vec![16],
        horizons: vec![10],
        clarabel_sample: 4,
        ..BenchConfig::default()
    };
    let rows = run_bench(&cfg, |_| {}).unwrap();
    let modes: Vec<&str> = rows.iter().map(|r| r.mode).collect();
    assert_eq!(modes, ["cold", "cold+p", "warm", "polish"]);
    let (cold, cold_p) = (&rows[0], &rows[1]);
    assert_eq!(cold_p.iters_median, cold.iters_median);
    assert_eq!(cold.polished_share, 0.0);
    assert!(cold_p.polished_share >= 0.8, "{}", cold_p.polished_share);
    assert!(cold.u0_rel_err_median > 1e-5, "{}", cold.u0_rel_err_median);
    assert!(
        cold_p.u0_rel_err_median < 1e-6,
        "{}",
        cold_p.u0_rel_err_median
    );
    assert!(cold_p.com_err_max_m < 1e-5, "{}", cold_p.com_err_max_m);
    let rows = run_bench(
        &BenchConfig {
            polish_rounds: 0,
            ..cfg
        },
        |_| {},
    )
    .unwrap();
    let modes: Vec<&str> = rows.iter().map(|r| r.mode).collect();
    assert_eq!(modes, ["cold", "warm"]);
}
