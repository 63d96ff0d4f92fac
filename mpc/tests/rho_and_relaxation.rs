//! Adaptive ρ (residual balancing) and over-relaxation: both still solve the QP (against
//! Clarabel), adaptive ρ rescues a badly chosen ρ, and each env's result stays independent of
//! its block mates, of compaction and of the thread count.
mod common;
use common::*;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::*;

fn max_diff(a: &EnvSolution, b: &EnvSolution) -> f64 {
    a.u.iter()
        .chain(&a.x)
        .flatten()
        .zip(b.u.iter().chain(&b.x).flatten())
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

/// With ρ three orders of magnitude too large, fixed-ρ ADMM runs into the iteration cap; with
/// residual balancing the same solver start converges to Clarabel's solution.
#[test]
fn adaptive_rho_converges_where_fixed_rho_hits_the_cap() {
    let mut rng = Rng(21);
    let probs: Vec<MpcProblem> = (0..8).map(|_| random_ltv(&mut rng, 4, 2, 8)).collect();
    let refs = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    let base = PiMpcSettings {
        rho: 1000.0,
        eps: 1e-7,
        max_iter: 3000,
        ..PiMpcSettings::default()
    };
    let mut fixed = PiMpcSolver::<f64>::new(base, probs.len(), 4, 2, 8).unwrap();
    let f = fixed.solve(&probs, WarmStart::Cold).unwrap().to_vec();
    let capped = f
        .iter()
        .filter(|s| s.status == SolveStatus::MaxIterations)
        .count();
    assert!(
        capped >= 6,
        "fixed rho = 1000 should hit the cap on most envs: {:?}",
        f.iter().map(|s| s.iterations).collect::<Vec<_>>()
    );
    let adaptive = PiMpcSettings {
        adaptive_rho: true,
        ..base
    };
    let mut solver = PiMpcSolver::<f64>::new(adaptive, probs.len(), 4, 2, 8).unwrap();
    let a = solver.solve(&probs, WarmStart::Cold).unwrap().to_vec();
    for (i, (s, r)) in a.iter().zip(&refs).enumerate() {
        assert_eq!(
            s.status,
            SolveStatus::Solved,
            "env {i}: {} iterations",
            s.iterations
        );
        let d = max_diff(s, r);
        assert!(d < 1e-4, "env {i}: max |adaptive - clarabel| = {d:e}");
    }
}

/// Over-relaxed ADMM (α = 1.6) converges to Clarabel's solution, on random LTV problems (f64)
/// and on centroidal problems with second-order cones (f64, with adaptive ρ as well).
#[test]
fn relaxation_solves_to_clarabel() {
    let mut rng = Rng(22);
    let probs: Vec<MpcProblem> = (0..5).map(|_| random_ltv(&mut rng, 3, 2, 6)).collect();
    let refs = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    let s = PiMpcSettings {
        relaxation: 1.6,
        eps: 1e-9,
        max_iter: 20_000,
        ..PiMpcSettings::default()
    };
    let mut solver = PiMpcSolver::<f64>::new(s, probs.len(), 3, 2, 6).unwrap();
    for (i, (sol, r)) in solver
        .solve(&probs, WarmStart::Cold)
        .unwrap()
        .iter()
        .zip(&refs)
        .enumerate()
    {
        assert_eq!(sol.status, SolveStatus::Solved, "env {i}");
        let d = max_diff(sol, r);
        assert!(d < 1e-5, "env {i}: max |relaxed - clarabel| = {d:e}");
    }
    let mut params = CentroidalParams::themis();
    params.friction_cone = FrictionConeMode::SecondOrderCone;
    let mut rng = Rng(23);
    let cprobs: Vec<MpcProblem> = (0..4)
        .map(|_| {
            build_centroidal_problem(
                &params,
                &random_centroidal_input(&mut rng, &params),
                &[0.0; 12],
            )
            .0
        })
        .collect();
    let crefs = solve_clarabel_batch(&cprobs, &ClarabelSettings::default()).unwrap();
    let cs = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        relaxation: 1.6,
        adaptive_rho: true,
        eps: 1e-7,
        max_iter: 20_000,
        ..PiMpcSettings::default()
    };
    let mut solver = PiMpcSolver::<f64>::new(cs, cprobs.len(), 9, 12, 10).unwrap();
    for (i, (sol, r)) in solver
        .solve(&cprobs, WarmStart::Cold)
        .unwrap()
        .iter()
        .zip(&crefs)
        .enumerate()
    {
        assert_eq!(sol.status, SolveStatus::Solved, "centroidal env {i}");
        let du: f64 = sol.u[0]
            .iter()
            .zip(&r.u[0])
            .map(|(p, q)| (p - q) * (p - q))
            .sum::<f64>()
            .sqrt();
        let rel = du / r.u[0].iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
        let dcom: f64 = sol
            .x
            .iter()
            .zip(&r.x)
            .flat_map(|(p, q)| p.iter().zip(q).take(3).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max);
        assert!(
            rel < 1e-4 && dcom < 1e-4,
            "centroidal env {i}: relative u0 error {rel:e}, CoM {dcom:e} m"
        );
        // the exact cone holds at the returned inputs
        for u in &sol.u {
            for f in [&u[0..3], &u[6..9]] {
                assert!(
                    (f[0] * f[0] + f[1] * f[1]).sqrt() <= params.mu * f[2] + 1e-6,
                    "centroidal env {i}: {f:?}"
                );
            }
        }
    }
}

/// Adaptive ρ and relaxation keep every env's arithmetic its own: each env of a warm-started
/// batch with compaction gets exactly its solo result (ρ changes at its own iterations), the
/// uncompacted batch agrees, and 1 and 2 threads agree.
#[test]
fn adaptive_rho_is_bit_identical_alone_in_a_batch_and_for_any_thread_count() {
    let envs = 19; // three blocks, the last one partial
    let first = centroidal_batch(31, envs);
    let other = centroidal_batch(32, envs);
    let second: Vec<MpcProblem> = (0..envs)
        .map(|i| {
            if i % 3 == 0 {
                first[i].clone()
            } else {
                other[i].clone()
            }
        })
        .collect();
    let settings = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        eps: 1e-3,
        max_iter: 400,
        adaptive_rho: true,
        rho_adapt_interval: 10,
        rho_adapt_tolerance: 1.5,
        relaxation: 1.5,
        ..PiMpcSettings::default()
    };
    let key = solution_bits;
    let run =
        |threads: usize, compact: bool, a: &[MpcProblem], b: &[MpcProblem], c: &[MpcProblem]| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let s = PiMpcSettings {
                    compact,
                    ..settings
                };
                let mut solver = PiMpcSolver::<f32>::new(s, a.len(), 9, 12, 10).unwrap();
                solver.solve(a, WarmStart::Cold).unwrap();
                let r2 = solver.solve(b, WarmStart::Unshifted).unwrap().to_vec();
                let r3 = solver.solve(c, WarmStart::Shifted).unwrap().to_vec();
                (r2, r3)
            })
        };
    let (b2, b3) = run(2, true, &first, &second, &other);
    // the adaptation must actually act in this test: ρ changes alter the iteration counts
    let (f2, _) = {
        let s = PiMpcSettings {
            adaptive_rho: false,
            ..settings
        };
        let mut solver = PiMpcSolver::<f32>::new(s, envs, 9, 12, 10).unwrap();
        solver.solve(&first, WarmStart::Cold).unwrap();
        (
            solver
                .solve(&second, WarmStart::Unshifted)
                .unwrap()
                .to_vec(),
            (),
        )
    };
    let changed = b2
        .iter()
        .zip(&f2)
        .filter(|(a, b)| a.iterations != b.iterations)
        .count();
    assert!(
        changed >= envs / 2,
        "adaptive rho should change most envs' iteration counts ({changed} of {envs})"
    );
    let (p2, p3) = run(1, false, &first, &second, &other);
    for i in 0..envs {
        assert_eq!(
            key(&b2[i]),
            key(&p2[i]),
            "env {i}: compacted 2 threads vs plain 1 thread"
        );
        assert_eq!(key(&b3[i]), key(&p3[i]), "env {i}: third solve");
    }
    for i in [0usize, 4, 17] {
        let (a2, a3) = run(
            1,
            true,
            &first[i..i + 1],
            &second[i..i + 1],
            &other[i..i + 1],
        );
        assert_eq!(key(&b2[i]), key(&a2[0]), "env {i}: in the batch vs alone");
        assert_eq!(
            key(&b3[i]),
            key(&a3[0]),
            "env {i}: third solve (warm start with its adapted rho) alone"
        );
    }
}

/// With ρ adapted every few iterations and a block handing on its running lanes as soon as one
/// stops, hand-offs fall on iterations where a lane's ρ has just changed: the next round must
/// resume those lanes with the factors of their new ρ. Every env of the compacted batch (a
/// cold solve, then a warm one) gets the bits of the uncompacted one, in both precisions.
/// (Checked to fail when a handed-on lane resumes with the factors of its previous ρ.)
#[test]
fn lanes_handed_on_right_after_a_rho_change_resume_with_its_factors() {
    fn check<T: Real>(probs: &[MpcProblem], interval: u32, eps: f64) -> usize {
        let settings = PiMpcSettings {
            rho: 3.0,
            input_scale: 0.05,
            eps,
            max_iter: 400,
            adaptive_rho: true,
            rho_adapt_interval: interval,
            rho_adapt_tolerance: 1.5,
            relaxation: 1.5,
            compact: true,
            compact_below: LANES - 1,
            ..PiMpcSettings::default()
        };
        let key = solution_bits;
        let run = |compact: bool| {
            let s = PiMpcSettings {
                compact,
                ..settings
            };
            let mut solver = PiMpcSolver::<T>::new(s, probs.len(), 9, 12, 10).unwrap();
            let cold = solver.solve(probs, WarmStart::Cold).unwrap().to_vec();
            let warm = solver.solve(probs, WarmStart::Unshifted).unwrap().to_vec();
            (cold, warm)
        };
        let (handed, plain) = (run(true), run(false));
        for (i, (h, p)) in handed.0.iter().zip(&plain.0).enumerate() {
            assert_eq!(key(h), key(p), "env {i}: cold, handed on vs uninterrupted");
        }
        for (i, (h, p)) in handed.1.iter().zip(&plain.1).enumerate() {
            assert_eq!(key(h), key(p), "env {i}: warm, handed on vs uninterrupted");
        }
        // distinct stop iterations: each is a hand-off in a compacted block
        let mut its: Vec<u32> = plain
            .0
            .iter()
            .chain(&plain.1)
            .map(|s| s.iterations)
            .collect();
        its.sort_unstable();
        its.dedup();
        its.len()
    }
    let probs = centroidal_batch(41, 48);
    let mut distinct = 0;
    for (interval, eps) in [(5, 1e-3), (10, 1e-3), (5, 1e-2), (10, 1e-2)] {
        distinct += check::<f32>(&probs, interval, eps);
        distinct += check::<f64>(&probs, interval, eps);
    }
    assert!(
        distinct >= 40,
        "the envs should stop at many different iterations (so blocks hand lanes on): {distinct}"
    );
}

#[test]
fn new_settings_are_validated_by_name() {
    for (s, field) in [
        (
            PiMpcSettings {
                relaxation: 2.0,
                ..PiMpcSettings::default()
            },
            "relaxation",
        ),
        (
            PiMpcSettings {
                rho_adapt_interval: 0,
                ..PiMpcSettings::default()
            },
            "rho_adapt_interval",
        ),
        (
            PiMpcSettings {
                rho_adapt_tolerance: 1.0,
                ..PiMpcSettings::default()
            },
            "rho_adapt_tolerance",
        ),
    ] {
        let err = PiMpcSolver::<f32>::new(s, 1, 1, 1, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{err}");
    }
    // defaults: adaptive ρ off, no relaxation (the reference algorithm)
    let d = PiMpcSettings::default();
    assert!(!d.adaptive_rho);
    assert_eq!(d.relaxation, 1.0);
}
