//! Batched stepping: determinism (twice, 1 vs 2 threads), masked resets, randomisation, pushes,
//! height-field, debug draw, argument errors.

use std::sync::Arc;

use mpcrl_sim::{
    BatchSim, DebugPrimitive, DebugRecorder, GroundConfig, Push, PushConfig, RandomizationConfig,
    SimConfig, SimError, draw_sensors, robots,
};

fn busy_config() -> SimConfig {
    SimConfig {
        randomization: RandomizationConfig {
            enabled: true,
            ..RandomizationConfig::default()
        },
        pushes: PushConfig {
            enabled: true,
            interval_secs: [0.2, 0.4],
            ..PushConfig::default()
        },
        ..SimConfig::default()
    }
}

/// Runs a small batch with randomisation, random pushes and masked resets; returns every
/// sensor value as bits.
fn run(threads: usize) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let model = Arc::new(robots::biped().expect("biped"));
        let mut sim = BatchSim::new(model.clone(), busy_config(), 6, 1234).expect("sim");
        let nj = model.joints.len();
        let mut out = Vec::new();
        for k in 0..60 {
            let actions: Vec<f32> = (0..6 * nj)
                .map(|i| ((k * 7 + i) as f32 * 0.37).sin())
                .collect();
            sim.step_actions(&actions).expect("step");
            if k == 30 {
                sim.reset_mask(&[true, false, true, false, false, true])
                    .expect("reset");
            }
            for s in sim.all_sensors() {
                out.extend(
                    s.base_pos_world_m
                        .iter()
                        .chain(&s.base_quat_world_xyzw)
                        .chain(&s.joint_pos_rad)
                        .chain(&s.joint_vel_radps)
                        .map(|x| x.to_bits()),
                );
                out.extend(
                    s.angular_momentum_com_world_kgm2ps
                        .iter()
                        .map(|x| x.to_bits()),
                );
                out.extend(
                    s.feet
                        .iter()
                        .flat_map(|f| f.contact_force_world_n)
                        .map(|x| x.to_bits()),
                );
            }
        }
        out
    })
}

#[test]
fn same_seed_is_bit_identical_twice_and_across_thread_counts() {
    let a = run(1);
    let b = run(1);
    let c = run(2);
    assert_eq!(a.len(), b.len());
    assert!(a == b, "two single-thread runs differ");
    assert!(a == c, "1 vs 2 threads differ");
}

#[test]
fn different_seeds_and_envs_differ_under_randomisation() {
    let model = Arc::new(robots::biped().expect("biped"));
    let sim = BatchSim::new(model.clone(), busy_config(), 3, 1).expect("sim");
    let g0 = sim.env_gains(0).expect("env 0").to_vec();
    let g1 = sim.env_gains(1).expect("env 1").to_vec();
    assert_ne!(g0, g1, "envs draw their own gains");
    let nominal = model.joints[0].pd.kp_nm_per_rad;
    let r = g0[0].kp_nm_per_rad / nominal;
    assert!((0.8..=1.2).contains(&r), "kp scale {r} outside [0.8, 1.2]");
    let m0 = sim.sensors(0).expect("env 0").total_mass_kg;
    let m1 = sim.sensors(1).expect("env 1").total_mass_kg;
    assert!(
        m0 != m1 && (24.0..=36.0).contains(&m0),
        "randomised masses {m0} {m1}"
    );
}

#[test]
fn masked_reset_touches_only_masked_envs() {
    let model = Arc::new(robots::biped().expect("biped"));
    let mut sim = BatchSim::new(model.clone(), SimConfig::default(), 3, 9).expect("sim");
    let q: Vec<f32> = model
        .default_joint_pos_rad()
        .iter()
        .map(|q| q + 0.3)
        .collect();
    let targets: Vec<f32> = q.iter().cycle().take(3 * q.len()).copied().collect();
    for _ in 0..20 {
        sim.step(&targets).expect("step");
    }
    let before: Vec<_> = sim.all_sensors().cloned().collect();
    sim.reset_envs(&[1]).expect("reset");
    let after: Vec<_> = sim.all_sensors().cloned().collect();
    assert_eq!(before[0], after[0]);
    assert_eq!(before[2], after[2]);
    assert_eq!(after[1].time_secs, 0.0);
    for (a, b) in after[1]
        .joint_pos_rad
        .iter()
        .zip(model.default_joint_pos_rad())
    {
        assert!((a - b).abs() < 1e-5, "reset joint {a} vs default {b}");
    }
    assert_eq!(sim.episode_count(1), Some(1));
    assert!(matches!(
        sim.reset_envs(&[3]),
        Err(SimError::BadEnv {
            env: 3,
            num_envs: 3
        })
    ));
    assert!(matches!(
        sim.step(&[0.0; 5]),
        Err(SimError::BadLength {
            expected: 36,
            got: 5,
            ..
        })
    ));
}

#[test]
fn scheduled_velocity_push_fires_at_its_time() {
    let model = Arc::new(robots::biped().expect("biped"));
    let cfg = SimConfig {
        ground: GroundConfig::None,
        gravity_mps2: 0.0,
        ..SimConfig::default()
    };
    let mut sim = BatchSim::new(model.clone(), cfg, 1, 2).expect("sim");
    let q0 = model.default_joint_pos_rad();
    sim.schedule_push(
        0,
        0.1,
        Push::Velocity {
            delta_linvel_world_mps: [1.0, 0.0, 0.0],
            delta_angvel_world_radps: [0.0; 3],
        },
    )
    .expect("schedule");
    let mut fired_at = None;
    for _ in 0..10 {
        let t_start = sim.sensors(0).expect("env").time_secs;
        sim.step(&q0).expect("step");
        let p = sim.sensors(0).expect("env").linear_momentum_world_kgmps[0];
        if fired_at.is_none() && p > 1.0 {
            fired_at = Some(t_start);
        }
    }
    let t = fired_at.expect("push fired");
    assert!(
        (t - 0.1).abs() < 0.011,
        "fired at the control step starting {t}"
    );
}

#[test]
fn height_field_ground_supports_the_robot() {
    let model = Arc::new(robots::biped().expect("biped"));
    let cfg = SimConfig {
        ground: GroundConfig::HeightField {
            size_m: [8.0, 8.0],
            cells: [40, 40],
            amplitude_m: 0.03,
            seed: 5,
        },
        ..SimConfig::default()
    };
    let mut sim = BatchSim::new(model.clone(), cfg, 1, 2).expect("sim");
    let q0 = model.default_joint_pos_rad();
    for _ in 0..50 {
        sim.step(&q0).expect("step");
    }
    let s = sim.sensors(0).expect("env");
    assert!(
        s.base_pos_world_m[2] > 0.8,
        "robot fell through the height-field: z = {}",
        s.base_pos_world_m[2]
    );
    let fz = s.total_foot_force_world_n()[2];
    assert!(fz > 0.5 * s.total_mass_kg * 9.81, "feet carry {fz} N");
}

#[test]
fn debug_draw_emits_contact_arrows_and_com() {
    let model = Arc::new(robots::biped().expect("biped"));
    let mut sim = BatchSim::new(model.clone(), SimConfig::default(), 1, 2).expect("sim");
    sim.step(&model.default_joint_pos_rad()).expect("step");
    let s = sim.sensors(0).expect("env");
    let mut rec = DebugRecorder::default();
    draw_sensors(s, 0.001, &mut rec);
    let arrows: Vec<_> = rec
        .primitives
        .iter()
        .filter(|p| matches!(p, DebugPrimitive::Arrow { .. }))
        .collect();
    assert_eq!(arrows.len(), 2, "one arrow per foot in contact");
    if let DebugPrimitive::Arrow {
        from_world_m,
        to_world_m,
        ..
    } = arrows[0]
    {
        let f = s.feet[0].contact_force_world_n;
        assert!((to_world_m[2] - from_world_m[2] - 0.001 * f[2]).abs() < 1e-5);
    }
    assert!(rec.primitives.iter().any(|p| matches!(p, DebugPrimitive::Sphere { center_world_m, .. } if *center_world_m == s.com_world_m)));
    // Poses for rendering: one per body, root first.
    let poses = sim.body_poses(0).expect("poses");
    assert_eq!(poses.len(), model.bodies.len());
    assert_eq!(poses[0].translation_m, s.base_pos_world_m);
}

/// Linear momentum of one free-floating biped (no ground, no gravity) after each of 40 control
/// steps at the default pose, with random pushes every 0.2–0.4 s at push scale `scale`.
fn free_floating_momenta(scale: f32) -> Vec<[f32; 3]> {
    let model = Arc::new(robots::biped().expect("biped"));
    let cfg = SimConfig {
        ground: GroundConfig::None,
        gravity_mps2: 0.0,
        pushes: PushConfig {
            enabled: true,
            interval_secs: [0.2, 0.4],
            ..PushConfig::default()
        },
        ..SimConfig::default()
    };
    let mut sim = BatchSim::new(model.clone(), cfg, 1, 99).expect("sim");
    sim.set_push_scale(scale).expect("scale");
    let q0 = model.default_joint_pos_rad();
    (0..40)
        .map(|_| {
            sim.step(&q0).expect("step");
            sim.sensors(0).expect("env").linear_momentum_world_kgmps
        })
        .collect()
}

#[test]
fn push_scale_multiplies_random_pushes_without_changing_their_draws() {
    let full = free_floating_momenta(1.0);
    let half = free_floating_momenta(0.5);
    let none = free_floating_momenta(0.0);
    // Free floating, the momentum changes only at pushes: 40 steps (0.8 s) hold at least two.
    let pushed = full
        .iter()
        .filter(|p| p.iter().any(|c| c.abs() > 0.05))
        .count();
    assert!(pushed > 20, "only {pushed} of 40 steps after a push");
    // Until the first push all three runs rest at zero momentum; at the first push the
    // postures are still identical, so half the scale gives exactly half the momentum. (Later
    // pushes act on the root's generalised velocity in postures that the earlier, differently
    // sized pushes made different, so they are not compared.)
    let first = full
        .iter()
        .position(|p| p.iter().any(|c| c.abs() > 0.05))
        .expect("a push");
    assert!(
        first > 5,
        "first push after {first} steps; the interval is 0.2–0.4 s"
    );
    for i in 0..3 {
        let (f, h) = (full[first][i], half[first][i]);
        assert!(
            (f - 2.0 * h).abs() <= 1e-3 * f.abs().max(1.0),
            "axis {i}: full {f} vs 2 × half {}",
            2.0 * h
        );
        assert!(
            full[first - 1][i].abs() < 1e-4 && half[first - 1][i].abs() < 1e-4,
            "moved before the push"
        );
    }
    // Scale 0: the pushes still fire (same draws) but move nothing.
    for (k, z) in none.iter().enumerate() {
        assert!(
            z.iter().all(|c| c.abs() < 1e-4),
            "step {k}: scale 0 moved the robot: {z:?}"
        );
    }
    // Bad scales are refused and leave the scale as it was.
    let model = Arc::new(robots::biped().expect("biped"));
    let mut sim = BatchSim::new(model, SimConfig::default(), 1, 1).expect("sim");
    for bad in [f32::NAN, -0.5, f32::INFINITY] {
        let err = sim.set_push_scale(bad).expect_err("bad scale accepted");
        assert!(err.to_string().contains("pushes.scale"), "{err}");
    }
    assert_eq!(sim.config().pushes.scale, 1.0);
}
