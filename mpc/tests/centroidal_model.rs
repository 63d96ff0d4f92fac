//! The centroidal model against hand-written physics, schedule and foothold formulas.
mod common;
use common::*;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::*;

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[test]
fn one_step_matches_newton_euler_with_constant_forces() {
    for with_hands in [false, true] {
        let params = CentroidalParams {
            with_hands,
            ..CentroidalParams::themis()
        };
        let nu = params.nu();
        let mut rng = Rng(21);
        let mut inp = random_centroidal_input(&mut rng, &params);
        inp.hands = [
            HandInput {
                pos_world_m: [0.4, 0.2, 1.0],
                in_contact: true,
            },
            HandInput {
                pos_world_m: [0.4, -0.2, 1.1],
                in_contact: false,
            },
        ];
        inp.external_force_world_n = [-20.0, 5.0, 0.0];
        let (p, contact) = build_centroidal_problem(&params, &inp, &vec![0.0; nu]);
        let u: Vec<f64> = (0..nu).map(|_| rng.uniform(-50.0, 50.0)).collect();
        let (m, dt) = (params.mass_kg, params.dt_secs);
        let x0 = &p.x0;
        let (c, l, k) = (
            [x0[0], x0[1], x0[2]],
            [x0[3], x0[4], x0[5]],
            [x0[6], x0[7], x0[8]],
        );
        // linearisation point: current xy, nominal height
        let cbar = [c[0], c[1], params.nominal_com_height_m];
        let mut f_sum = [
            inp.external_force_world_n[0] as f64,
            inp.external_force_world_n[1] as f64,
            inp.external_force_world_n[2] as f64,
        ];
        let mut k_dot = [0.0; 3];
        for foot in 0..2 {
            if !contact.stance[0][foot] {
                continue;
            }
            let r = contact.footholds_world_m[0][foot].map(|v| v as f64);
            let f = [u[6 * foot], u[6 * foot + 1], u[6 * foot + 2]];
            let tau = [u[6 * foot + 3], u[6 * foot + 4], u[6 * foot + 5]];
            let lever = cross([r[0] - cbar[0], r[1] - cbar[1], r[2] - cbar[2]], f);
            for i in 0..3 {
                f_sum[i] += f[i];
                k_dot[i] += lever[i] + tau[i];
            }
        }
        if with_hands {
            let r = inp.hands[0].pos_world_m.map(|v| v as f64);
            let f = [u[12], u[13], u[14]];
            let lever = cross([r[0] - cbar[0], r[1] - cbar[1], r[2] - cbar[2]], f);
            for i in 0..3 {
                f_sum[i] += f[i];
                k_dot[i] += lever[i];
            }
        }
        let g = [0.0, 0.0, -9.81];
        let mut expect = [0.0; 9];
        for i in 0..3 {
            expect[i] = c[i] + dt * l[i] / m + dt * dt / 2.0 * (g[i] + f_sum[i] / m);
            expect[3 + i] = l[i] + dt * (m * g[i] + f_sum[i]);
            expect[6 + i] = k[i] + dt * k_dot[i];
        }
        let mut got = p.e[0].clone();
        for i in 0..9 {
            for j in 0..9 {
                got[i] += p.a[0][i * 9 + j] * x0[j];
            }
            for j in 0..nu {
                got[i] += p.b[0][i * nu + j] * u[j];
            }
        }
        for i in 0..9 {
            assert!(
                (got[i] - expect[i]).abs() < 1e-9 * (1.0 + expect[i].abs()),
                "hands {with_hands} row {i}: {} vs {}",
                got[i],
                expect[i]
            );
        }
        // swing foot and non-contact hand are pinned to zero
        for (kk, st) in contact.stance.iter().enumerate() {
            for foot in 0..2 {
                if !st[foot] {
                    assert!(
                        (0..6).all(|j| p.u_min[kk][6 * foot + j] == 0.0
                            && p.u_max[kk][6 * foot + j] == 0.0)
                    );
                }
            }
            if with_hands {
                assert!((15..18).all(|j| p.u_max[kk][j] == 0.0));
                assert_eq!(p.u_max[kk][12], 300.0);
            }
        }
    }
}

#[test]
fn schedule_and_raibert_footholds_follow_the_formulas() {
    let params = CentroidalParams::themis();
    let mut inp = CentroidalInput::standing(&params);
    inp.gait_phase_rad = std::f32::consts::FRAC_PI_2;
    inp.command_body = [0.5, 0.0, 0.0];
    let (_, contact) = build_centroidal_problem(&params, &inp, &[0.0; 12]);
    let w = std::f64::consts::TAU / 0.9;
    for k in 0..10 {
        let phi = std::f64::consts::FRAC_PI_2 + w * 0.07 * k as f64;
        let right = phi.sin() < 0.0;
        let left = (phi + std::f64::consts::PI).sin() < 0.0;
        assert_eq!(contact.stance[k], [left, right], "stage {k}");
    }
    // φ = π/2: left in stance at k = 0; right starts in swing and lands when φ_k passes π:
    // π/2 + 2π/0.9·0.07·k > π ⇔ k > 3.21 → k = 4.
    assert_eq!(contact.stance[0], [true, false]);
    let lt = contact.landing_targets[1].expect("right foot lands in the horizon");
    assert_eq!(lt.stage, 4);
    // a_4 = c_x + 5·dt·v_x; foothold = a_4 + v·(0.5·0.9)/2, y = −hip offset
    let expect_x = 5.0 * 0.07 * 0.5 + 0.5 * 0.45 / 2.0;
    assert!(
        (lt.pos_world_m[0] as f64 - expect_x).abs() < 1e-6,
        "{:?}",
        lt.pos_world_m
    );
    assert!((lt.pos_world_m[1] as f64 + 0.15).abs() < 1e-6);
    // left foot stays at its measured position until its own touchdown
    assert_eq!(contact.footholds_world_m[0][0], inp.foot_pos_world_m[0]);
    // reference: x advances by v dt per stage, height nominal, momentum m v
    for (k, r) in contact.state_refs.iter().enumerate() {
        assert!((r[0] as f64 - 0.5 * 0.07 * (k + 1) as f64).abs() < 1e-6);
        assert!((r[2] - 1.17).abs() < 1e-6);
        assert!((r[3] - 37.0 * 0.5).abs() < 1e-4);
    }
}

#[test]
fn standing_plan_carries_the_weight() {
    let params = CentroidalParams {
        solver: PiMpcSettings {
            eps: 1e-3,
            max_iter: 5000,
            rho: 30.0,
            ..Default::default()
        },
        ..CentroidalParams::themis()
    };
    let mut planner = CentroidalPlanner::new(params.clone(), 2).unwrap();
    let mut inputs = vec![CentroidalInput::standing(&params); 2];
    inputs[1].gait_phase_rad = 1.0;
    let plans = planner.plan(&inputs).unwrap().to_vec();
    for plan in &plans {
        assert_eq!(
            plan.status,
            SolveStatus::Solved,
            "residual {} after {}",
            plan.residual,
            plan.iterations
        );
        assert_eq!(plan.states.len(), 10);
        let fz: f32 = (0..2).map(|f| plan.foot_wrenches[0][f][2]).sum();
        assert!((fz - 37.0 * 9.81).abs() < 0.05 * 37.0 * 9.81, "fz {fz}");
        for (k, st) in plan.contact.stance.iter().enumerate() {
            for f in 0..2 {
                if !st[f] {
                    assert!(plan.foot_wrenches[k][f].iter().all(|v| v.abs() < 1e-3));
                }
            }
        }
    }
    // reset zeroes the env's memory
    planner.reset_env(1).unwrap();
    assert!(planner.plans()[1].states.is_empty());
    assert!(planner.reset_env(2).is_err());
}

#[test]
fn second_order_cone_planner_keeps_forces_in_the_cone() {
    let params = CentroidalParams {
        friction_cone: FrictionConeMode::SecondOrderCone,
        solver: PiMpcSettings {
            eps: 1e-5,
            max_iter: 5000,
            rho: 30.0,
            ..Default::default()
        },
        ..CentroidalParams::themis()
    };
    let mut rng = Rng(8);
    let inputs: Vec<CentroidalInput> = (0..8)
        .map(|_| random_centroidal_input(&mut rng, &params))
        .collect();
    let mut planner = CentroidalPlanner::new(params.clone(), 8).unwrap();
    let plans = planner.plan(&inputs).unwrap().to_vec();
    let refs = solve_clarabel_batch(planner.last_problems(), &ClarabelSettings::default()).unwrap();
    for (plan, r) in plans.iter().zip(&refs) {
        for w in &plan.foot_wrenches {
            for f in w {
                let ft = (f[0] * f[0] + f[1] * f[1]).sqrt();
                assert!(ft <= 0.6 * f[2] + 1e-2, "{f:?}");
            }
        }
        let d = (0..2)
            .flat_map(|f| (0..3).map(move |j| (f, j)))
            .map(|(f, j)| (plan.foot_wrenches[0][f][j] as f64 - r.u[0][6 * f + j]).abs())
            .fold(0.0, f64::max);
        assert!(d < 5.0, "u0 differs from Clarabel's SOC solution by {d} N");
    }
}

#[test]
fn plan_sample_interpolates_and_clamps() {
    let mut plan = CentroidalPlan {
        dt_secs: 0.1,
        ..Default::default()
    };
    for i in 0..4 {
        let v = i as f32;
        plan.states
            .push([v, 2.0 * v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, v * v]);
    }
    let s = plan.sample(0.15).unwrap();
    assert!((s.com_world_m[0] - 1.5).abs() < 1e-6);
    assert!((s.com_world_m[1] - 3.0).abs() < 1e-6);
    // k_z = i²: rates (k[i+1]-k[i])/dt = 10, 30, 50, 50 → at 1.5: 40
    assert!((s.ang_mom_rate_world_kgm2ps2[2] - 40.0).abs() < 1e-4);
    // clamped to index N−2 = 2
    let s = plan.sample(10.0).unwrap();
    assert!((s.com_world_m[0] - 2.0).abs() < 1e-6);
    let s = plan.sample(-1.0).unwrap();
    assert_eq!(s.com_world_m[0], 0.0);
    assert!(CentroidalPlan::default().sample(0.0).is_none());
}

#[test]
fn a_standing_command_is_planned_in_double_support_unless_the_released_schedule_is_asked_for() {
    let mut params = CentroidalParams::themis();
    let mut inp = CentroidalInput::standing(&params);
    inp.gait_phase_rad = 0.3;
    // s_cmd = ‖(0.06, 0.02)‖ + 0.03 = 0.093 ≤ 0.1: standing.
    inp.command_body = [0.06, 0.02, 0.03];
    let (p, contact) = build_centroidal_problem(&params, &inp, &[0.0; 12]);
    assert!(
        contact.stance.iter().all(|s| *s == [true, true]),
        "{:?}",
        contact.stance
    );
    assert!(contact.landing_targets.iter().all(Option::is_none));
    // Both feet may push: the z-force bound of each foot is open at every stage.
    for k in 0..10 {
        assert_eq!(p.u_max[k][2], 800.0, "left f_z max at stage {k}");
        assert_eq!(p.u_max[k][8], 800.0, "right f_z max at stage {k}");
    }
    // The released schedule: alternating single support from the clock, as for walking.
    params.double_support_when_standing = false;
    let (_, released) = build_centroidal_problem(&params, &inp, &[0.0; 12]);
    let w = std::f64::consts::TAU / 0.9;
    for k in 0..10 {
        let phi = 0.3 + w * 0.07 * k as f64;
        assert_eq!(
            released.stance[k],
            [(phi + std::f64::consts::PI).sin() < 0.0, phi.sin() < 0.0],
            "stage {k}"
        );
    }
    // Just above the threshold (0.101): walking, single support.
    params.double_support_when_standing = true;
    inp.command_body = [0.101, 0.0, 0.0];
    let (_, walking) = build_centroidal_problem(&params, &inp, &[0.0; 12]);
    assert!(walking.stance.iter().any(|s| *s != [true, true]));
}
