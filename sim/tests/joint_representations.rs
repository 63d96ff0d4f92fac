//! Impulse joints against multibody joints: the same model and targets give the same joint
//! angles at build time, and free-flight motion under PD stays close to the reduced-coordinate
//! solution; pushes and momentum behave alike.

use std::sync::Arc;

use mpcrl_sim::{BatchSim, GroundConfig, Push, ResetConfig, SimConfig, robots};

fn config(impulse: bool) -> SimConfig {
    let c = SimConfig {
        ground: GroundConfig::None,
        gravity_mps2: 0.0,
        reset: ResetConfig {
            joint_pos_rad: 0.3,
            ..ResetConfig::default()
        },
        ..SimConfig::default()
    };
    if impulse { c.impulse_joints() } else { c }
}

#[test]
fn joint_sensors_agree_with_multibody_at_reset_for_both_robots() {
    for model in [
        robots::biped().expect("biped"),
        robots::themis().expect("themis"),
    ] {
        let model = Arc::new(model);
        let mb = BatchSim::new(model.clone(), config(false), 3, 5).expect("multibody sim");
        let im = BatchSim::new(model.clone(), config(true), 3, 5).expect("impulse sim");
        for e in 0..3 {
            let (a, b) = (mb.sensors(e).expect("env"), im.sensors(e).expect("env"));
            let moved = a
                .joint_pos_rad
                .iter()
                .zip(&model.default_joint_pos_rad())
                .any(|(q, q0)| (q - q0).abs() > 0.01);
            assert!(moved, "{}: reset noise did not move the joints", model.name);
            for (j, (qa, qb)) in a.joint_pos_rad.iter().zip(&b.joint_pos_rad).enumerate() {
                assert!(
                    (qa - qb).abs() < 1e-4,
                    "{} env {e} joint {j}: multibody {qa}, impulse {qb}",
                    model.name
                );
            }
            for (k, (pa, pb)) in a.com_world_m.iter().zip(&b.com_world_m).enumerate() {
                assert!(
                    (pa - pb).abs() < 1e-5,
                    "{} CoM[{k}] {pa} vs {pb}",
                    model.name
                );
            }
        }
    }
}

#[test]
fn free_flight_pd_motion_tracks_the_multibody_solution() {
    let model = Arc::new(robots::biped().expect("biped"));
    let mut sims = [false, true].map(|imp| {
        let c = SimConfig {
            reset: ResetConfig::default(),
            ..config(imp)
        };
        BatchSim::new(model.clone(), c, 1, 5).expect("sim")
    });
    let q0 = model.default_joint_pos_rad();
    let (mut diff2, mut motion2) = (0.0f64, 0.0f64);
    for k in 0..50 {
        let t = k as f32 * 0.02;
        let targets: Vec<f32> = q0
            .iter()
            .enumerate()
            .map(|(i, q)| q + 0.3 * (4.0 * t + i as f32).sin())
            .collect();
        for s in &mut sims {
            s.step(&targets).expect("step");
        }
        let (a, b) = (
            sims[0].sensors(0).expect("env"),
            sims[1].sensors(0).expect("env"),
        );
        for ((qa, qb), q) in a.joint_pos_rad.iter().zip(&b.joint_pos_rad).zip(&q0) {
            diff2 += f64::from(qa - qb).powi(2);
            motion2 += f64::from(qa - q).powi(2);
        }
    }
    // Armature (0.01 kg·m² on the biped's joints) is not simulated by impulse joints, so the
    // light links answer target steps faster and the trajectories differ in the transients
    // (up to 0.09 rad right after the first step); a sign or frame error would make the
    // difference as large as the motion itself.
    let ratio = (diff2 / motion2).sqrt();
    eprintln!("ratio {ratio}");
    assert!(
        ratio < 0.2,
        "RMS joint-angle difference is {ratio} of the RMS motion"
    );
}

#[test]
fn velocity_push_moves_the_whole_robot_with_impulse_joints() {
    let model = Arc::new(robots::biped().expect("biped"));
    let c = SimConfig {
        reset: ResetConfig::default(),
        ..config(true)
    };
    let mut sim = BatchSim::new(model.clone(), c, 1, 3).expect("sim");
    let s0 = sim.sensors(0).expect("env").clone();
    let dv = [0.4f32, -0.3, 0.2];
    sim.push(
        0,
        Push::Velocity {
            delta_linvel_world_mps: dv,
            delta_angvel_world_radps: [0.0; 3],
        },
    )
    .expect("push");
    sim.step(&model.default_joint_pos_rad()).expect("step");
    let s1 = sim.sensors(0).expect("env");
    let m = s1.total_mass_kg;
    for k in 0..3 {
        let dp = s1.linear_momentum_world_kgmps[k] - s0.linear_momentum_world_kgmps[k];
        assert!(
            (dp - m * dv[k]).abs() <= 0.05 * m * dv[k].abs(),
            "axis {k}: dp {dp}, M dv {}",
            m * dv[k]
        );
    }
}
