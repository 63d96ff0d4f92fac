//! Warm start, NaN isolation, validation errors, JSON round trip, determinism.
mod common;
use common::*;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::*;

#[test]
fn warm_start_cuts_iterations() {
    let probs = centroidal_batch(2, 16);
    let settings = PiMpcSettings {
        eps: 1e-4,
        max_iter: 5000,
        rho: 30.0,
        ..Default::default()
    };
    let mut s = PiMpcSolver::<f32>::new(settings, 16, 9, 12, 10).unwrap();
    let cold: Vec<u32> = s
        .solve(&probs, WarmStart::Cold)
        .unwrap()
        .iter()
        .map(|x| x.iterations)
        .collect();
    let warm: Vec<u32> = s
        .solve(&probs, WarmStart::Unshifted)
        .unwrap()
        .iter()
        .map(|x| x.iterations)
        .collect();
    let (c, w): (u32, u32) = (cold.iter().sum(), warm.iter().sum());
    assert!(w * 2 < c, "warm {w} vs cold {c} iterations");

    // Closed loop with the planner: shifted warm start vs cold, same inputs.
    let params = CentroidalParams {
        solver: settings,
        ..CentroidalParams::themis()
    };
    let mut rng = Rng(9);
    let mut inputs: Vec<CentroidalInput> = (0..8)
        .map(|_| random_centroidal_input(&mut rng, &params))
        .collect();
    let mut warm_p = CentroidalPlanner::new(params.clone(), 8).unwrap();
    let mut cold_p = CentroidalPlanner::new(
        CentroidalParams {
            warm_start: false,
            ..params.clone()
        },
        8,
    )
    .unwrap();
    let (mut wsum, mut csum) = (0u32, 0u32);
    for step in 0..6 {
        let wi: u32 = warm_p
            .plan(&inputs)
            .unwrap()
            .iter()
            .map(|p| p.iterations)
            .sum();
        let ci: u32 = cold_p
            .plan(&inputs)
            .unwrap()
            .iter()
            .map(|p| p.iterations)
            .sum();
        if step > 0 {
            wsum += wi;
            csum += ci;
        }
        // advance each env along its own plan by one MPC step
        let plans = warm_p.plans().to_vec();
        for (inp, plan) in inputs.iter_mut().zip(&plans) {
            let x = plan.states[0];
            inp.com_world_m = [x[0], x[1], x[2]];
            inp.lin_mom_world_kgmps = [x[3], x[4], x[5]];
            inp.ang_mom_world_kgm2ps = [x[6], x[7], x[8]];
            inp.gait_phase_rad +=
                (std::f64::consts::TAU * params.dt_secs / params.gait_period_secs) as f32;
            inp.base_yaw_rad += inp.command_body[2] * params.dt_secs as f32;
        }
    }
    assert!(wsum < csum, "closed loop warm {wsum} vs cold {csum}");
}

/// A double integrator (position, velocity; acceleration input, dt 0.1 s) on a position ramp
/// at 0.5 m/s, starting on it: the optimum is known by hand (x_k on the ramp, u = 0, zero
/// cost). One step later the problem is the same ramp advanced by a stage, so the previous
/// solution shifted by a stage, with its last stage carried along the dynamics (the input
/// held, x_N = A x_{N−1} + B u), is exactly the new optimum: the warm solve stops at once.
/// Repeating the old last stage would leave x_N one stage (5 cm) behind the ramp.
fn ramp_problem(start_stage: usize, n: usize) -> MpcProblem {
    let (dt, v) = (0.1, 0.5);
    let pos = |k: usize| (start_stage + k) as f64 * dt * v;
    MpcProblem {
        nx: 2,
        nu: 1,
        horizon_steps: n,
        a: vec![vec![1.0, dt, 0.0, 1.0]],
        b: vec![vec![dt * dt / 2.0, dt]; n],
        e: vec![vec![0.0, 0.0]],
        x0: vec![pos(0), v],
        u_prev: vec![0.0],
        x_ref: (1..=n).map(|k| vec![pos(k), v]).collect(),
        u_ref: vec![vec![0.0]; n],
        weights: Weights {
            q_diag: vec![1.0, 1.0],
            qf_diag: vec![10.0, 10.0],
            r_diag: vec![1.0],
            r_rate_diag: vec![1.0],
        },
        x_min: vec![],
        x_max: vec![],
        u_min: vec![vec![-10.0]; n],
        u_max: vec![vec![10.0]; n],
        cones: None,
    }
}

fn check_ramp<T: Real>(tol: f64, eps: f64) {
    let n = 8;
    let settings = PiMpcSettings {
        eps: eps / 100.0,
        max_iter: 20_000,
        ..Default::default()
    };
    // the first solve converges 100× tighter than the warm solve's stop
    let mut s = PiMpcSolver::<T>::new(settings, 1, 2, 1, n).unwrap();
    let first = s
        .solve(&[ramp_problem(0, n)], WarmStart::Cold)
        .unwrap()
        .to_vec();
    assert_eq!(first[0].status, SolveStatus::Solved);
    s.set_settings(PiMpcSettings { eps, ..settings }).unwrap();
    let next = ramp_problem(1, n);
    let warm = s
        .solve(&[next.clone()], WarmStart::Shifted)
        .unwrap()
        .to_vec();
    assert_eq!(warm[0].status, SolveStatus::Solved);
    assert!(
        warm[0].iterations <= 2,
        "{}: shifted warm start took {} iterations (cold {}), residual {:e}",
        std::any::type_name::<T>(),
        warm[0].iterations,
        first[0].iterations,
        warm[0].residual
    );
    for (k, (x, r)) in warm[0].x.iter().zip(&next.x_ref).enumerate() {
        assert!(
            max_abs_diff(&[x.clone()], &[r.clone()]) < tol,
            "stage {k}: {x:?} vs {r:?}"
        );
    }
    for u in &warm[0].u {
        assert!(u[0].abs() < tol, "{u:?}");
    }
}

#[test]
fn shifted_warm_start_carries_the_last_stage_along_the_dynamics() {
    check_ramp::<f64>(1e-6, 1e-8);
    check_ramp::<f32>(1e-4, 1e-4);
}

#[test]
fn nan_input_fails_only_that_env() {
    let mut probs = centroidal_batch(3, 12);
    let reference = {
        let mut s = PiMpcSolver::<f32>::new(PiMpcSettings::default(), 12, 9, 12, 10).unwrap();
        s.solve(&probs, WarmStart::Cold).unwrap().to_vec()
    };
    probs[5].x0[3] = f64::NAN;
    probs[9].b[2][7] = f64::INFINITY;
    for warm in [WarmStart::Cold, WarmStart::Shifted] {
        let mut s = PiMpcSolver::<f32>::new(PiMpcSettings::default(), 12, 9, 12, 10).unwrap();
        let sols = s.solve(&probs, warm).unwrap();
        for (i, (a, r)) in sols.iter().zip(&reference).enumerate() {
            if i == 5 || i == 9 {
                assert_eq!(a.status, SolveStatus::NumericalError);
                assert!(a.u[0][0].is_nan());
            } else {
                assert_eq!(a, r, "env {i} changed by a NaN neighbour");
            }
        }
    }
    let c = solve_clarabel(&probs[5], 5, &ClarabelSettings::default()).unwrap();
    assert_eq!(c.status, SolveStatus::NumericalError);
    // Planner: NaN measurement → that env's plan is a numerical error, the others are fine.
    let params = CentroidalParams::themis();
    let mut planner = CentroidalPlanner::new(params.clone(), 4).unwrap();
    let mut inputs = vec![CentroidalInput::standing(&params); 4];
    inputs[2].com_world_m[0] = f32::NAN;
    let plans = planner.plan(&inputs).unwrap();
    assert_eq!(plans[2].status, SolveStatus::NumericalError);
    assert!(
        plans
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != 2)
            .all(|(_, p)| p.status != SolveStatus::NumericalError && p.states[0][0].is_finite())
    );
}

#[test]
fn bad_dimensions_name_field_env_and_stage() {
    let mut probs = centroidal_batch(4, 3);
    probs[1].b[4].pop();
    let mut s = PiMpcSolver::<f64>::new(PiMpcSettings::default(), 3, 9, 12, 10).unwrap();
    let msg = s.solve(&probs, WarmStart::Cold).unwrap_err().to_string();
    assert_eq!(
        msg,
        "env 1: field `b` stage 4: expected length 108, got 107"
    );

    let mut probs = centroidal_batch(4, 3);
    probs[2].u_min[3][2] = 5.0;
    probs[2].u_max[3][2] = 1.0;
    let msg = ProblemBatch::new(probs).unwrap_err().to_string();
    assert!(
        msg.starts_with(
            "env 2: field `u_min` stage 3 index 2: lower bound 5 exceeds upper bound 1"
        ),
        "{msg}"
    );

    let mut probs = centroidal_batch(4, 2);
    probs[0].weights.r_rate_diag[0] = 0.0;
    let msg = solve_clarabel_batch(&probs, &ClarabelSettings::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("env 0: field `weights.r_rate_diag` index 0: expected > 0"),
        "{msg}"
    );

    let mut probs = centroidal_batch(4, 2);
    probs[1].x_ref.pop();
    let msg = ProblemBatch::new(probs).unwrap_err().to_string();
    assert_eq!(msg, "env 1: field `x_ref`: expected length 10, got 9");

    let probs = centroidal_batch(4, 2);
    let mut s = PiMpcSolver::<f32>::new(PiMpcSettings::default(), 3, 9, 12, 10).unwrap();
    assert!(
        s.solve(&probs, WarmStart::Cold)
            .unwrap_err()
            .to_string()
            .contains("expected 3 envs, got 2")
    );
    let bad = PiMpcSettings {
        rho: -1.0,
        ..Default::default()
    };
    assert!(
        PiMpcSolver::<f32>::new(bad, 1, 9, 12, 10)
            .unwrap_err()
            .to_string()
            .contains("`rho`")
    );
}

#[test]
fn json_round_trip() {
    let mut probs = centroidal_batch(6, 3);
    let params = CentroidalParams {
        friction_cone: FrictionConeMode::SecondOrderCone,
        ..CentroidalParams::themis()
    };
    probs
        .push(build_centroidal_problem(&params, &CentroidalInput::standing(&params), &[0.0; 12]).0);
    let batch = ProblemBatch::new(probs).unwrap();
    let text = batch.to_json().unwrap();
    let back = ProblemBatch::from_json(&text).unwrap();
    assert_eq!(batch, back);
    // unknown field is rejected with its name
    let bad = text.replacen("\"horizon_steps\"", "\"horizon\": 3, \"horizon_steps\"", 1);
    let err = ProblemBatch::from_json(&bad).unwrap_err().to_string();
    assert!(err.contains("unknown field `horizon`"), "{err}");
    // solutions too
    let mut s = PiMpcSolver::<f64>::new(PiMpcSettings::default(), 3, 9, 12, 10).unwrap();
    let sols = SolutionBatch {
        solver: "pimpc-f64".into(),
        solutions: s
            .solve(&batch.problems[..3], WarmStart::Cold)
            .unwrap()
            .to_vec(),
    };
    assert_eq!(
        SolutionBatch::from_json(&sols.to_json().unwrap()).unwrap(),
        sols
    );
    // params
    let p = CentroidalParams::compact_biped();
    let t = serde_json::to_string(&p).unwrap();
    assert_eq!(serde_json::from_str::<CentroidalParams>(&t).unwrap(), p);
    assert!(serde_json::from_str::<CentroidalParams>(r#"{"mass":3}"#).is_err());
}

#[test]
fn bit_identical_for_repeat_and_thread_count() {
    let probs = centroidal_batch(7, 37); // not a multiple of the lane count
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = PiMpcSolver::<f32>::new(PiMpcSettings::default(), 37, 9, 12, 10).unwrap();
            let a = s.solve(&probs, WarmStart::Cold).unwrap().to_vec();
            let b = s.solve(&probs, WarmStart::Shifted).unwrap().to_vec();
            (a, b)
        })
    };
    let (a1, b1) = run(1);
    let (a2, b2) = run(2);
    let (a3, _) = run(2);
    let bits = |v: &[EnvSolution]| {
        v.iter()
            .flat_map(|s| s.u.iter().chain(&s.x).flatten().map(|x| x.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a1), bits(&a2));
    assert_eq!(bits(&b1), bits(&b2));
    assert_eq!(bits(&a2), bits(&a3));
    // a solve of env 3 alone gives the same bits as inside the batch
    let mut s = PiMpcSolver::<f32>::new(PiMpcSettings::default(), 1, 9, 12, 10).unwrap();
    let alone = s.solve(&probs[3..4], WarmStart::Cold).unwrap().to_vec();
    assert_eq!(bits(&alone), bits(&a1[3..4]));
}

#[test]
fn batch_file_solve_and_reference_check() {
    use mpcrl_mpc::io::{
        Backend, check_against_reference, read_batch, solve_batch, write_solutions,
    };
    let dir = std::env::temp_dir().join(format!("mpcrl_mpc_io_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("batch.json");
    let mut rng = Rng(4);
    let batch = ProblemBatch::new((0..3).map(|_| random_ltv(&mut rng, 3, 2, 4)).collect()).unwrap();
    std::fs::write(&input, batch.to_json().unwrap()).unwrap();
    let read = read_batch(&input).unwrap();
    assert_eq!(read, batch);
    let settings = PiMpcSettings {
        eps: 1e-9,
        max_iter: 20_000,
        ..Default::default()
    };
    let sols = solve_batch(&read, Backend::PiMpcF64, settings).unwrap();
    let out = dir.join("solution.json");
    write_solutions(&out, &sols).unwrap();
    let back = SolutionBatch::from_json(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(back, sols);
    for row in check_against_reference(&read, &sols.solutions).unwrap() {
        assert_eq!(row.reference_status, SolveStatus::Solved);
        assert!(
            row.max_input_diff < 1e-5 && row.max_state_diff < 1e-5,
            "{row:?}"
        );
    }
    let err = read_batch(&dir.join("missing.json"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.json"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Compaction: in a warm-started batch where half of every block stops at once, the running
/// envs are re-packed into new blocks; every env must get exactly the result of solving it
/// alone (one env, one block, no compaction) and of the same batch without compaction.
#[test]
fn compaction_gives_each_env_its_solo_result() {
    let envs = 24; // more than one block (16 lanes: a full one and a part-filled one)
    let first = centroidal_batch(11, envs);
    let other = centroidal_batch(12, envs);
    // even envs re-solve their converged problem (stop within a few iterations), odd envs get
    // a new problem (run much longer)
    let second: Vec<MpcProblem> = (0..envs)
        .map(|i| {
            if i % 2 == 0 {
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
        ..PiMpcSettings::default()
    };
    let run = |compact: bool, probs1: &[MpcProblem], probs2: &[MpcProblem]| {
        let s = PiMpcSettings {
            compact,
            ..settings
        };
        let mut solver = PiMpcSolver::<f32>::new(s, probs1.len(), 9, 12, 10).unwrap();
        solver.solve(probs1, WarmStart::Cold).unwrap();
        solver.solve(probs2, WarmStart::Unshifted).unwrap().to_vec()
    };
    let key = solution_bits;
    let compacted = run(true, &first, &second);
    let plain = run(false, &first, &second);
    let its: Vec<u32> = compacted.iter().map(|s| s.iterations).collect();
    let even_max = its.iter().step_by(2).max().copied().unwrap();
    let odd_min = its.iter().skip(1).step_by(2).min().copied().unwrap();
    assert!(
        even_max * 4 < odd_min,
        "the batch must have blocks that are half done early (iterations {its:?})"
    );
    for i in 0..envs {
        assert_eq!(
            key(&compacted[i]),
            key(&plain[i]),
            "env {i}: compacted vs uncompacted batch"
        );
        let alone = run(true, &first[i..i + 1], &second[i..i + 1]);
        assert_eq!(
            key(&compacted[i]),
            key(&alone[0]),
            "env {i}: in the batch vs alone"
        );
    }
    // the warm starts stored after a compacted solve are those of the env alone too
    let s3 = PiMpcSettings {
        compact: true,
        ..settings
    };
    let mut batch = PiMpcSolver::<f32>::new(s3, envs, 9, 12, 10).unwrap();
    batch.solve(&first, WarmStart::Cold).unwrap();
    batch.solve(&second, WarmStart::Unshifted).unwrap();
    let third = batch.solve(&other, WarmStart::Shifted).unwrap().to_vec();
    for i in [1usize, 6, 23] {
        let mut one = PiMpcSolver::<f32>::new(s3, 1, 9, 12, 10).unwrap();
        one.solve(&first[i..i + 1], WarmStart::Cold).unwrap();
        one.solve(&second[i..i + 1], WarmStart::Unshifted).unwrap();
        let alone = one
            .solve(&other[i..i + 1], WarmStart::Shifted)
            .unwrap()
            .to_vec();
        assert_eq!(
            key(&third[i]),
            key(&alone[0]),
            "env {i}: third solve, warm start after compaction"
        );
    }
}

/// The returned states are the rollout of the returned inputs through the dynamics (checked
/// here in f64 by the test's own loop), and the rollout is closer to Clarabel's exact states
/// than the ADMM copy z (`rollout_states = false`) at the planner's 200 iterations.
#[test]
fn rollout_states_follow_the_dynamics_and_beat_the_copy() {
    let probs = centroidal_batch(5, 16);
    let base = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        eps: 0.0,
        max_iter: 200,
        ..PiMpcSettings::default()
    };
    let mut s = PiMpcSolver::<f32>::new(base, 16, 9, 12, 10).unwrap();
    let roll = s.solve(&probs, WarmStart::Cold).unwrap().to_vec();
    let mut s = PiMpcSolver::<f32>::new(
        PiMpcSettings {
            rollout_states: false,
            ..base
        },
        16,
        9,
        12,
        10,
    )
    .unwrap();
    let copy = s.solve(&probs, WarmStart::Cold).unwrap().to_vec();
    let exact = solve_clarabel_batch(&probs, &ClarabelSettings::default()).unwrap();
    let (mut e_roll, mut e_copy) = (Vec::new(), Vec::new());
    for ((p, r), (c, x)) in probs.iter().zip(&roll).zip(copy.iter().zip(&exact)) {
        assert_eq!(r.u, c.u, "inputs do not depend on how states are reported");
        let mut xk = p.x0.clone();
        for k in 0..p.horizon_steps {
            let (a, b, e) = (p.a_k(k), &p.b[k], p.e_k(k));
            let next: Vec<f64> = (0..9)
                .map(|i| {
                    e[i] + (0..9).map(|j| a[i * 9 + j] * xk[j]).sum::<f64>()
                        + (0..12).map(|j| b[i * 12 + j] * r.u[k][j]).sum::<f64>()
                })
                .collect();
            for i in 0..9 {
                assert!(
                    (next[i] - r.x[k][i]).abs() <= 1e-9 * (1.0 + next[i].abs()),
                    "stage {k} state {i}"
                );
            }
            xk = next;
        }
        let com_err = |s: &EnvSolution| {
            s.x.iter()
                .zip(&x.x)
                .flat_map(|(a, b)| (0..3).map(move |i| (a[i] - b[i]).abs()))
                .fold(0.0f64, f64::max)
        };
        e_roll.push(com_err(r));
        e_copy.push(com_err(c));
    }
    e_roll.sort_by(f64::total_cmp);
    e_copy.sort_by(f64::total_cmp);
    let (mr, mc) = (e_roll[8], e_copy[8]);
    assert!(
        mr < 0.5 * mc,
        "median CoM error: rollout {mr} m vs copy {mc} m"
    );
}

/// A double integrator (position, velocity; dt 0.1 s) under a constant drift of −1 m/s² that one
/// of two acceleration inputs must cancel, tracking a 0.5 m/s ramp: input a carries the load up
/// to absolute stage `switch_stage`, input b from there on (the other is boxed to zero, like a
/// lifting and a landing foot). The optimum is close to the ramp with the active input at 1.
fn handover_problem(start_stage: usize, switch_stage: usize, n: usize) -> MpcProblem {
    let (dt, v, g) = (0.1, 0.5, 1.0);
    let pos = |k: usize| (start_stage + k) as f64 * dt * v;
    let col = [dt * dt / 2.0, dt];
    let b_active = |k: usize| start_stage + k >= switch_stage;
    MpcProblem {
        nx: 2,
        nu: 2,
        horizon_steps: n,
        a: vec![vec![1.0, dt, 0.0, 1.0]],
        b: (0..n)
            .map(|k| {
                if b_active(k) {
                    vec![0.0, col[0], 0.0, col[1]]
                } else {
                    vec![col[0], 0.0, col[1], 0.0]
                }
            })
            .collect(),
        e: vec![vec![-g * col[0], -g * col[1]]],
        x0: vec![pos(0), v],
        u_prev: vec![g, 0.0],
        x_ref: (1..=n).map(|k| vec![pos(k), v]).collect(),
        u_ref: (0..n)
            .map(|k| {
                if b_active(k) {
                    vec![0.0, g]
                } else {
                    vec![g, 0.0]
                }
            })
            .collect(),
        weights: Weights {
            q_diag: vec![1.0, 1.0],
            qf_diag: vec![10.0, 10.0],
            r_diag: vec![1.0, 1.0],
            r_rate_diag: vec![1e-2, 1e-2],
        },
        x_min: vec![],
        x_max: vec![],
        u_min: (0..n)
            .map(|k| {
                if b_active(k) {
                    vec![0.0, -10.0]
                } else {
                    vec![-10.0, 0.0]
                }
            })
            .collect(),
        u_max: (0..n)
            .map(|k| {
                if b_active(k) {
                    vec![0.0, 10.0]
                } else {
                    vec![10.0, 0.0]
                }
            })
            .collect(),
        cones: None,
    }
}

/// The shifted warm start when the input that carries the load changes at the new last stage
/// (design decision 20): the held input is boxed to zero there, so the old extension (the held
/// input clipped) dropped the load and left x_N falling; fitting the last input to the stage
/// before's effect on the state hands the load over. Measured when this test was written (f64,
/// eps 1e-4, cold 106 iterations): the fit's warm start took 20 iterations, the clipped held
/// input 32. The solution is checked against Clarabel.
#[test]
fn shifted_warm_start_hands_the_last_stage_input_over() {
    let n = 8;
    let settings = PiMpcSettings {
        eps: 1e-4,
        max_iter: 20_000,
        ..Default::default()
    };
    let tight = PiMpcSettings {
        eps: 1e-10,
        ..settings
    };
    // the first problem has no handover in its horizon; the next one has it at its last stage
    let mut s = PiMpcSolver::<f64>::new(tight, 1, 2, 2, n).unwrap();
    let first = s
        .solve(&[handover_problem(0, n, n)], WarmStart::Cold)
        .unwrap()
        .to_vec();
    assert_eq!(first[0].status, SolveStatus::Solved);
    s.set_settings(settings).unwrap();
    let next = handover_problem(1, n, n);
    let warm = s
        .solve(&[next.clone()], WarmStart::Shifted)
        .unwrap()
        .to_vec();
    let mut c = PiMpcSolver::<f64>::new(settings, 1, 2, 2, n).unwrap();
    let cold = c.solve(&[next.clone()], WarmStart::Cold).unwrap().to_vec();
    eprintln!(
        "handover: warm {} cold {} iterations",
        warm[0].iterations, cold[0].iterations
    );
    assert_eq!(warm[0].status, SolveStatus::Solved);
    assert_eq!(cold[0].status, SolveStatus::Solved);
    assert!(
        warm[0].iterations * 4 <= cold[0].iterations,
        "shifted warm start took {} iterations, cold {}",
        warm[0].iterations,
        cold[0].iterations
    );
    let r = solve_clarabel(&next, 0, &ClarabelSettings::default()).unwrap();
    assert!(
        max_abs_diff(&warm[0].u, &r.u) < 3e-3,
        "{:?} vs {:?}",
        warm[0].u,
        r.u
    );
    assert!(
        max_abs_diff(&warm[0].x, &r.x) < 3e-3,
        "{:?} vs {:?}",
        warm[0].x,
        r.x
    );
    let last = &r.u[n - 1];
    assert!(
        last[0].abs() < 1e-6 && (last[1] - 1.0).abs() < 0.05,
        "{last:?}"
    );
}

/// A solver that has solved other batches before (one with a NaN env, whose old solution
/// is all NaN) returns, for a cold solve, exactly what a new solver returns: the returned
/// solutions reuse the previous ones' vectors, and nothing of their old contents may remain.
#[test]
fn a_used_solver_returns_what_a_new_one_does() {
    let first = centroidal_batch(11, 37);
    let mut with_nan = centroidal_batch(12, 37);
    with_nan[20].x0[0] = f64::NAN;
    let probs = centroidal_batch(13, 37);
    for rollout_states in [true, false] {
        let settings = PiMpcSettings {
            rollout_states,
            ..PiMpcSettings::default()
        };
        let mut used = PiMpcSolver::<f32>::new(settings, 37, 9, 12, 10).unwrap();
        used.solve(&first, WarmStart::Cold).unwrap();
        used.solve(&with_nan, WarmStart::Shifted).unwrap();
        assert_eq!(
            used.solutions()[20].status,
            SolveStatus::NumericalError,
            "the NaN env must leave a NaN solution behind"
        );
        let again = used.solve(&probs, WarmStart::Cold).unwrap().to_vec();
        let mut new = PiMpcSolver::<f32>::new(settings, 37, 9, 12, 10).unwrap();
        let fresh = new.solve(&probs, WarmStart::Cold).unwrap().to_vec();
        for (i, (a, f)) in again.iter().zip(&fresh).enumerate() {
            assert_eq!(a, f, "env {i}, rollout_states {rollout_states}");
        }
    }
}

#[test]
fn bench_scaling_reports_the_per_round_ratios_of_alternated_cold_solves() {
    use mpcrl_mpc::bench::{BenchConfig, process_cpu_secs, run_scaling};
    let cfg = BenchConfig {
        envs: vec![16, 32],
        horizons: vec![8, 4, 8],
        cold_iters: 20,
        scaling_rounds: 3,
        ..BenchConfig::default()
    };
    let mut seen = Vec::new();
    let rows = run_scaling(&cfg, |r| seen.push((r.envs, r.horizon))).unwrap();
    // one row per (envs, distinct horizon), horizons ascending, streamed as measured
    let keys: Vec<(usize, usize)> = rows.iter().map(|r| (r.envs, r.horizon)).collect();
    assert_eq!(keys, vec![(16, 4), (16, 8), (32, 4), (32, 8)]);
    assert_eq!(seen, keys);
    let cpu_readable = process_cpu_secs().is_finite();
    for pair in rows.chunks(2) {
        let (base, long) = (&pair[0], &pair[1]);
        for r in pair {
            assert_eq!(r.base_horizon, 4);
            assert_eq!(r.wall_secs.len(), 3);
            assert_eq!(r.cpu_secs.len(), 3);
            assert!(
                r.wall_secs.iter().all(|t| t.is_finite() && *t > 0.0),
                "{r:?}"
            );
            if cpu_readable {
                assert!(
                    r.cpu_secs.iter().all(|t| t.is_finite() && *t >= 0.0),
                    "{r:?}"
                );
            }
        }
        assert_eq!(base.wall_ratio.median, 1.0);
        assert_eq!((base.wall_ratio.min, base.wall_ratio.max), (1.0, 1.0));
        assert_eq!(long.linear_ratio(), 2.0);
        // the statistics are those of the same round's ratios, recomputed here
        let mut ratios: Vec<f64> = (0..3)
            .map(|i| long.wall_secs[i] / base.wall_secs[i])
            .collect();
        ratios.sort_by(f64::total_cmp);
        assert_eq!(long.wall_ratio.min, ratios[0]);
        assert_eq!(long.wall_ratio.median, ratios[1]);
        assert_eq!(long.wall_ratio.max, ratios[2]);
        if cpu_readable {
            let mut c: Vec<f64> = (0..3)
                .map(|i| long.cpu_secs[i] / base.cpu_secs[i])
                .filter(|x| !x.is_nan())
                .collect();
            c.sort_by(f64::total_cmp);
            if c.len() == 3 {
                assert_eq!(long.cpu_ratio.median, c[1]);
            }
        }
    }
    // nothing to compare: one horizon, or no rounds
    let one = BenchConfig {
        horizons: vec![6, 6],
        ..cfg.clone()
    };
    assert!(run_scaling(&one, |_| {}).unwrap().is_empty());
    let none = BenchConfig {
        scaling_rounds: 0,
        ..cfg
    };
    assert!(run_scaling(&none, |_| {}).unwrap().is_empty());
}
