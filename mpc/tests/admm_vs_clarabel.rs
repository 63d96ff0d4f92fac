//! π^n MPC against the Clarabel reference and against hand-computed solutions.
mod common;
use common::*;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::*;

/// The default forms of the x̄ and the Δu step.
fn default_steps() -> (StepForm, StepForm) {
    let d = PiMpcSettings::default();
    (d.state_step, d.input_step)
}

#[allow(clippy::too_many_arguments)]
fn tight<T: Real>(
    n_env: usize,
    nx: usize,
    nu: usize,
    n: usize,
    rho: f64,
    eps: f64,
    iters: u32,
    (state_step, input_step): (StepForm, StepForm),
) -> PiMpcSolver<T> {
    PiMpcSolver::<T>::new(
        PiMpcSettings {
            rho,
            eps,
            max_iter: iters,
            state_step,
            input_step,
            ..Default::default()
        },
        n_env,
        nx,
        nu,
        n,
    )
    .unwrap()
}

fn rel_u0(a: &EnvSolution, r: &EnvSolution) -> f64 {
    let n: f64 = r.u[0].iter().map(|v| v * v).sum::<f64>().sqrt();
    let d: f64 = a.u[0]
        .iter()
        .zip(&r.u[0])
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt();
    d / n.max(1.0)
}

fn com_err(a: &EnvSolution, r: &EnvSolution) -> f64 {
    a.x.iter()
        .zip(&r.x)
        .map(|(p, q)| (0..3).map(|i| (p[i] - q[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}

#[test]
fn random_ltv_matches_clarabel_f64_and_f32() {
    let mut rng = Rng(11);
    let (nx, nu, n, envs) = (4, 2, 8, 12);
    let probs: Vec<MpcProblem> = (0..envs).map(|_| random_ltv(&mut rng, nx, nu, n)).collect();
    let refs = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    assert!(refs.iter().all(|r| r.status == SolveStatus::Solved));
    // some boxes must be active, or the test would not exercise the projection
    let active = refs
        .iter()
        .flat_map(|r| r.u.iter().flatten())
        .filter(|u| (u.abs() - 0.5).abs() < 1e-6)
        .count();
    assert!(active > 10, "only {active} active bounds");
    // the defaults (low-rank x̄ step, dense Δu step) and the other form of each step
    for steps in [
        (StepForm::LowRank, StepForm::Dense),
        (StepForm::Dense, StepForm::LowRank),
    ] {
        let mut s64 = tight::<f64>(envs, nx, nu, n, 1.0, 1e-10, 20_000, steps);
        let sols = s64.solve(&probs, WarmStart::Cold).unwrap();
        for (a, r) in sols.iter().zip(&refs) {
            assert_eq!(a.status, SolveStatus::Solved, "{steps:?}");
            let (du, dx) = (max_abs_diff(&a.u, &r.u), max_abs_diff(&a.x, &r.x));
            assert!(du < 1e-5, "{steps:?}: u diff {du}");
            assert!(dx < 1e-5, "{steps:?}: x diff {dx}");
        }
    }
    for (portable_kernels, (state_step, input_step)) in [
        (false, (StepForm::LowRank, StepForm::Dense)),
        (true, (StepForm::LowRank, StepForm::Dense)),
        (false, (StepForm::Dense, StepForm::LowRank)),
    ] {
        let settings = PiMpcSettings {
            eps: 1e-5,
            max_iter: 20_000,
            portable_kernels,
            state_step,
            input_step,
            ..Default::default()
        };
        let mut s32 = PiMpcSolver::<f32>::new(settings, envs, nx, nu, n).unwrap();
        let sols = s32.solve(&probs, WarmStart::Cold).unwrap();
        for (a, r) in sols.iter().zip(&refs) {
            assert!(
                max_abs_diff(&a.u, &r.u) < 2e-3,
                "{state_step:?}/{input_step:?} f32 u diff {}",
                max_abs_diff(&a.u, &r.u)
            );
            assert!(
                max_abs_diff(&a.x, &r.x) < 2e-3,
                "{state_step:?}/{input_step:?} f32 x diff {}",
                max_abs_diff(&a.x, &r.x)
            );
        }
    }
}

#[test]
fn centroidal_matches_clarabel_f64_and_f32() {
    let params = CentroidalParams::themis();
    let mut rng = Rng(5);
    let envs = 16;
    let probs: Vec<MpcProblem> = (0..envs)
        .map(|_| {
            build_centroidal_problem(
                &params,
                &random_centroidal_input(&mut rng, &params),
                &[0.0; 12],
            )
            .0
        })
        .collect();
    let refs = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    assert!(refs.iter().all(|r| r.status == SolveStatus::Solved));
    for steps in [
        (StepForm::LowRank, StepForm::Dense),
        (StepForm::Dense, StepForm::LowRank),
    ] {
        // f64 at residual 1e-7: first input within 1e-4 (relative), CoM trajectory within 0.1 mm
        let mut s64 = tight::<f64>(envs, 9, 12, 10, 30.0, 1e-7, 30_000, steps);
        let sols = s64.solve(&probs, WarmStart::Cold).unwrap();
        for (a, r) in sols.iter().zip(&refs) {
            assert_eq!(
                a.status,
                SolveStatus::Solved,
                "{steps:?}: residual {}",
                a.residual
            );
            assert!(rel_u0(a, r) < 1e-4, "{steps:?}: rel u0 {}", rel_u0(a, r));
            assert!(com_err(a, r) < 1e-4, "{steps:?}: com {}", com_err(a, r));
        }
        // f32 at residual 1e-5: first input within 5e-3 (relative), CoM within 1 mm
        let mut s32 = tight::<f32>(envs, 9, 12, 10, 30.0, 1e-5, 30_000, steps);
        let sols = s32.solve(&probs, WarmStart::Cold).unwrap();
        for (a, r) in sols.iter().zip(&refs) {
            assert!(
                rel_u0(a, r) < 5e-3,
                "{steps:?}: f32 rel u0 {} (status {:?}, residual {})",
                rel_u0(a, r),
                a.status,
                a.residual
            );
            assert!(com_err(a, r) < 1e-3, "{steps:?}: f32 com {}", com_err(a, r));
        }
    }
}

/// Centroidal problems of the 18-input hands model: both hands in contact 0.4 m in front of
/// the CoM, 0.2 m to each side.
fn hands_batch(seed: u64, envs: usize) -> Vec<MpcProblem> {
    let params = CentroidalParams {
        with_hands: true,
        ..CentroidalParams::themis()
    };
    let mut rng = Rng(seed);
    (0..envs)
        .map(|_| {
            let mut inp = random_centroidal_input(&mut rng, &params);
            let (s, c) = inp.base_yaw_rad.sin_cos();
            let com = inp.com_world_m;
            for (hand, side) in inp.hands.iter_mut().zip([1.0f32, -1.0]) {
                hand.pos_world_m = [
                    com[0] + 0.4 * c - 0.2 * side * s,
                    com[1] + 0.4 * s + 0.2 * side * c,
                    com[2],
                ];
                hand.in_contact = true;
            }
            build_centroidal_problem(&params, &inp, &[0.0; 18]).0
        })
        .collect()
}

/// The 18-input hands model (nu = 2nx, where the low-rank Δu step pays): both Δu forms
/// against Clarabel, f64 and f32. With 18 inputs B_k has a 9-dimensional null space and only
/// the small force weights fix the split between hands and feet: u₀ agrees with Clarabel to
/// 1.1e-3 (relative) at every residual from 1e-5 to 1e-9 (measured with the dense Δu step,
/// f64 and f32), while the CoM trajectory agrees to 6e-7 m. The bounds are the accuracy target for u₀ and
/// the 12-input test's for the CoM.
#[test]
fn hands_model_matches_clarabel_with_both_input_steps() {
    let probs = hands_batch(29, 8);
    let refs = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    assert!(refs.iter().all(|r| r.status == SolveStatus::Solved));
    // the hands must carry force in the reference, or the hand columns of B would not matter
    let hand_force = refs
        .iter()
        .map(|r| r.u[0][12..].iter().map(|v| v.abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(hand_force > 1.0, "hand force {hand_force} N");
    // the planner's ρ and input scaling: at ρ = 30, scale 1 (the 12-input test's) some envs
    // need more than 30 000 iterations to reach 1e-7 here
    let solver = |eps: f64, input_step| PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        eps,
        max_iter: 30_000,
        input_step,
        ..PiMpcSettings::default()
    };
    for input_step in [StepForm::Dense, StepForm::LowRank] {
        let mut s64 = PiMpcSolver::<f64>::new(solver(1e-7, input_step), 8, 9, 18, 10).unwrap();
        for (a, r) in s64
            .solve(&probs, WarmStart::Cold)
            .unwrap()
            .iter()
            .zip(&refs)
        {
            assert_eq!(a.status, SolveStatus::Solved, "{input_step:?}");
            let (u0, com) = (rel_u0(a, r), com_err(a, r));
            assert!(u0 < 5e-3, "{input_step:?}: rel u0 {u0}");
            assert!(com < 1e-4, "{input_step:?}: com {com}");
        }
        let mut s32 = PiMpcSolver::<f32>::new(solver(1e-5, input_step), 8, 9, 18, 10).unwrap();
        for (a, r) in s32
            .solve(&probs, WarmStart::Cold)
            .unwrap()
            .iter()
            .zip(&refs)
        {
            assert_eq!(a.status, SolveStatus::Solved, "{input_step:?} f32");
            let (u0, com) = (rel_u0(a, r), com_err(a, r));
            assert!(u0 < 5e-3, "{input_step:?}: f32 rel u0 {u0}");
            assert!(com < 1e-3, "{input_step:?}: f32 com {com}");
        }
    }
}

/// The low-rank (Woodbury) and the dense forms of the x̄ and the Δu step are the same
/// iteration in exact arithmetic: after a fixed number of f64 iterations from zero, on problems
/// with dense A_k, B_k (random LTV) and with sparse ones (centroidal, 12 and 18 inputs), the
/// iterates of every combination differ from the all-dense one only by rounding.
#[test]
fn low_rank_and_dense_steps_take_the_same_iterates() {
    let mut rng = Rng(23);
    let ltv: Vec<MpcProblem> = (0..9).map(|_| random_ltv(&mut rng, 4, 2, 6)).collect();
    let cen = centroidal_batch(3, 9);
    let hands = hands_batch(31, 9);
    for (probs, nx, nu, n, rho) in [
        (&ltv, 4, 2, 6, 1.0),
        (&cen, 9, 12, 10, 3.0),
        (&hands, 9, 18, 10, 3.0),
    ] {
        let solve = |steps| {
            let mut s = tight::<f64>(probs.len(), nx, nu, n, rho, 0.0, 60, steps);
            s.solve(probs, WarmStart::Cold).unwrap().to_vec()
        };
        let de = solve((StepForm::Dense, StepForm::Dense));
        let scale = de
            .iter()
            .flat_map(|s| s.u.iter().chain(&s.x).flatten())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        for steps in [
            (StepForm::LowRank, StepForm::LowRank),
            (StepForm::LowRank, StepForm::Dense),
            (StepForm::Dense, StepForm::LowRank),
        ] {
            let lr = solve(steps);
            for (a, b) in lr.iter().zip(&de) {
                assert_eq!(a.iterations, 60);
                let (du, dx) = (max_abs_diff(&a.u, &b.u), max_abs_diff(&a.x, &b.x));
                assert!(
                    du <= 1e-9 * scale && dx <= 1e-9 * scale,
                    "nx {nx}, {steps:?}: u {du}, x {dx}, scale {scale}"
                );
            }
        }
        // and the iterates are not trivially equal: the test would notice a step that is
        // ignored (both zero) — 60 iterations move far from the zero start
        assert!(scale > 1e-2, "scale {scale}");
    }
}

/// One stage, one state, one input: u* = clip([q b (r − a x0 − e) + w up] / (q b² + r_u + w)).
#[test]
fn scalar_problem_has_the_hand_computed_solution() {
    let (a, b, e, x0, up, r, q, ru, w) = (0.9, 2.0, 0.1, 1.0, 0.2, 3.0, 4.0, 0.5, 0.25);
    let mk = |umax: f64| MpcProblem {
        nx: 1,
        nu: 1,
        horizon_steps: 1,
        a: vec![vec![a]],
        b: vec![vec![b]],
        e: vec![vec![e]],
        x0: vec![x0],
        u_prev: vec![up],
        x_ref: vec![vec![r]],
        u_ref: vec![vec![0.0]],
        weights: Weights {
            q_diag: vec![0.0],
            qf_diag: vec![q],
            r_diag: vec![ru],
            r_rate_diag: vec![w],
        },
        x_min: vec![],
        x_max: vec![],
        u_min: vec![vec![-10.0]],
        u_max: vec![vec![umax]],
        cones: None,
    };
    let u_free = (q * b * (r - a * x0 - e) + w * up) / (q * b * b + ru + w);
    // 4·2·(3 − 0.9 − 0.1) + 0.25·0.2 = 16.05 over 4·4 + 0.5 + 0.25 = 16.75
    assert!((u_free - 16.05 / 16.75).abs() < 1e-12);
    for umax in [10.0, 0.5] {
        let p = mk(umax);
        let expect_u = u_free.min(umax);
        let expect_x = a * x0 + b * expect_u + e;
        let c = solve_clarabel(&p, 0, &ClarabelSettings::default()).unwrap();
        assert!(
            (c.u[0][0] - expect_u).abs() < 1e-7,
            "clarabel {} vs {expect_u}",
            c.u[0][0]
        );
        let mut s = tight::<f64>(1, 1, 1, 1, 1.0, 1e-12, 10_000, default_steps());
        let sol = &s.solve(std::slice::from_ref(&p), WarmStart::Cold).unwrap()[0];
        assert!(
            (sol.u[0][0] - expect_u).abs() < 1e-8,
            "admm {} vs {expect_u}",
            sol.u[0][0]
        );
        assert!((sol.x[0][0] - expect_x).abs() < 1e-8);
    }
}

/// A double integrator pushed sideways: the unconstrained force leaves the friction cone.
fn cone_problem(kind: ConeKind) -> MpcProblem {
    // state: (px, py, vx, vy, vz); input: (fx, fy, fz) with gravity on vz
    let (nx, nu, n, dt) = (5, 3, 6, 0.1);
    let mut a = vec![0.0; nx * nx];
    for i in 0..nx {
        a[i * nx + i] = 1.0;
    }
    a[2] = dt; // px += dt vx
    a[nx + 3] = dt; // py += dt vy
    let mut b = vec![0.0; nx * nu];
    b[2 * nu] = dt;
    b[3 * nu + 1] = dt;
    b[4 * nu + 2] = dt;
    MpcProblem {
        nx,
        nu,
        horizon_steps: n,
        a: vec![a],
        b: vec![b; n],
        e: vec![vec![0.0, 0.0, 0.0, 0.0, -9.81 * dt]],
        x0: vec![0.0; 5],
        u_prev: vec![0.0, 0.0, 9.81],
        x_ref: (1..=n).map(|_| vec![1.0, -0.5, 0.0, 0.0, 0.0]).collect(),
        u_ref: vec![vec![0.0; 3]; n],
        weights: Weights {
            q_diag: vec![10.0, 10.0, 1.0, 1.0, 10.0],
            qf_diag: vec![50.0, 50.0, 5.0, 5.0, 50.0],
            r_diag: vec![1e-3; 3],
            r_rate_diag: vec![1e-2; 3],
        },
        x_min: vec![],
        x_max: vec![],
        u_min: vec![vec![-20.0, -20.0, 0.0]; n],
        u_max: vec![vec![20.0, 20.0, 30.0]; n],
        cones: Some(FrictionCones {
            kind,
            groups: vec![ConeGroup {
                first_input: 0,
                mu: 0.5,
            }],
        }),
    }
}

#[test]
fn friction_cones_are_satisfied_and_match_clarabel() {
    for kind in [ConeKind::SecondOrder, ConeKind::Pyramid] {
        let p = cone_problem(kind);
        let mut free = p.clone();
        free.cones = None;
        let c_free = solve_clarabel(&free, 0, &ClarabelSettings::default()).unwrap();
        let violates = c_free
            .u
            .iter()
            .any(|u| (u[0] * u[0] + u[1] * u[1]).sqrt() > 0.5 * u[2] + 1e-3);
        assert!(
            violates,
            "the box-only solution must leave the cone, or the test proves nothing"
        );
        let c = solve_clarabel(&p, 0, &ClarabelSettings::default()).unwrap();
        assert_eq!(c.status, SolveStatus::Solved);
        for precision in ["f64", "f32"] {
            let sol = if precision == "f64" {
                tight::<f64>(1, 5, 3, 6, 1.0, 1e-10, 50_000, default_steps())
                    .solve(std::slice::from_ref(&p), WarmStart::Cold)
                    .unwrap()[0]
                    .clone()
            } else {
                tight::<f32>(1, 5, 3, 6, 1.0, 1e-6, 50_000, default_steps())
                    .solve(std::slice::from_ref(&p), WarmStart::Cold)
                    .unwrap()[0]
                    .clone()
            };
            let tol = if precision == "f64" { 1e-5 } else { 2e-3 };
            let slack = if precision == "f64" { 1e-9 } else { 1e-5 };
            for u in &sol.u {
                let ok = match kind {
                    ConeKind::SecondOrder => {
                        (u[0] * u[0] + u[1] * u[1]).sqrt() <= 0.5 * u[2] + slack
                    }
                    ConeKind::Pyramid => {
                        u[0].abs() <= 0.5 * u[2] + slack && u[1].abs() <= 0.5 * u[2] + slack
                    }
                };
                assert!(ok, "{kind:?} {precision}: {u:?} outside the cone");
                assert!(u[2] <= 30.0 + slack && u[2] >= -slack);
            }
            let d = max_abs_diff(&sol.u, &c.u) / 30.0;
            assert!(
                d < tol,
                "{kind:?} {precision}: relative input diff {d} (status {:?})",
                sol.status
            );
        }
    }
}

/// The planner's default settings (f32, ρ = 3, input_scale = 0.05, 200 iterations, cold) reach
/// the accuracy target on the benchmark family: median relative u₀ error ≤ 5e-3.
#[test]
fn planner_defaults_reach_5e3_in_200_iterations() {
    let params = CentroidalParams::themis();
    let envs = 48;
    let probs: Vec<MpcProblem> = mpcrl_mpc::bench::random_inputs(&params, envs, 0)
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let refs = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    let settings = PiMpcSettings {
        eps: 0.0,
        ..params.solver
    };
    assert_eq!(settings.max_iter, 200);
    let mut s = PiMpcSolver::<f32>::new(settings, envs, 9, 12, 10).unwrap();
    let sols = s.solve(&probs, WarmStart::Cold).unwrap();
    let mut rel: Vec<f64> = sols.iter().zip(&refs).map(|(a, r)| rel_u0(a, r)).collect();
    rel.sort_by(f64::total_cmp);
    assert!(rel[envs / 2] < 5e-3, "median rel u0 {}", rel[envs / 2]);
    // the same iterations with the reference scaling (ρ = 1, input_scale = 1) are far worse
    let mut s = PiMpcSolver::<f32>::new(
        PiMpcSettings {
            eps: 0.0,
            ..PiMpcSettings::default()
        },
        envs,
        9,
        12,
        10,
    )
    .unwrap();
    let sols = s.solve(&probs, WarmStart::Cold).unwrap();
    let mut rel_ref: Vec<f64> = sols.iter().zip(&refs).map(|(a, r)| rel_u0(a, r)).collect();
    rel_ref.sort_by(f64::total_cmp);
    assert!(rel_ref[envs / 2] > 5.0 * rel[envs / 2]);
}

/// The planner's warm-start tolerance stops a closed-loop re-plan (one MPC step along the
/// plan, shifted warm start) at the accuracy against Clarabel: median relative u₀
/// error ≤ 5e-3 and median CoM trajectory error ≤ 1 mm, in fewer iterations than the cap.
#[test]
fn planner_tolerance_meets_the_accuracy_target_warm() {
    let params = CentroidalParams::themis();
    let cfg = mpcrl_mpc::bench::BenchConfig {
        envs: vec![128],
        horizons: vec![10],
        warm_eps: params.solver.eps,
        cold_iters: 200,
        clarabel_sample: 128,
        ..Default::default()
    };
    let rows = mpcrl_mpc::bench::run_bench(&cfg, |_| {}).unwrap();
    let warm = rows.iter().find(|r| r.mode == "warm").unwrap();
    assert!(warm.u0_rel_err_median <= 5e-3, "{warm:?}");
    assert!(warm.com_err_median_m <= 1e-3, "{warm:?}");
    assert!(warm.iters_median < 150.0, "{warm:?}");
}
