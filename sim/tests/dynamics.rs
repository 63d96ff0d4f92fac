//! Momentum, CoM and push checks against hand-computed impulses, conservation laws and finite
//! differences of positions.

use std::sync::Arc;

use mpcrl_sim::{BatchSim, GroundConfig, Push, SimConfig, robots};

fn free_flight_config() -> SimConfig {
    SimConfig {
        ground: GroundConfig::None,
        gravity_mps2: 0.0,
        decimation: 1,
        ..SimConfig::default()
    }
}

fn wiggle(model: &mpcrl_sim::RobotModel, t: f32) -> Vec<f32> {
    model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| j.default_pos_rad + 0.3 * (6.0 * t + i as f32).sin())
        .collect()
}

fn norm(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
fn force_push_changes_momentum_by_the_impulse() {
    let model = Arc::new(robots::biped().expect("biped loads"));
    let mut sim = BatchSim::new(model.clone(), free_flight_config(), 1, 3).expect("sim");
    let q0 = model.default_joint_pos_rad();
    let p0 = sim.sensors(0).expect("env 0").linear_momentum_world_kgmps;
    let force = [40.0, -25.0, 10.0];
    let duration = 0.2;
    sim.push(
        0,
        Push::Force {
            force_world_n: force,
            duration_secs: duration,
        },
    )
    .expect("push");
    for _ in 0..60 {
        sim.step(&q0).expect("step");
    }
    let p1 = sim.sensors(0).expect("env 0").linear_momentum_world_kgmps;
    for k in 0..3 {
        let expected = force[k] * duration;
        let got = p1[k] - p0[k];
        assert!(
            (got - expected).abs() <= 0.05 * expected.abs(),
            "axis {k}: Δp {got} vs F·T {expected}"
        );
    }
}

#[test]
fn velocity_push_changes_momentum_by_mass_times_dv() {
    let model = Arc::new(robots::themis().expect("themis loads"));
    let mut sim = BatchSim::new(model.clone(), free_flight_config(), 1, 4).expect("sim");
    let q0 = model.default_joint_pos_rad();
    sim.step(&q0).expect("step");
    let s0 = sim.sensors(0).expect("env 0").clone();
    let dv = [0.5, -0.3, 0.2];
    sim.push(
        0,
        Push::Velocity {
            delta_linvel_world_mps: dv,
            delta_angvel_world_radps: [0.0; 3],
        },
    )
    .expect("push");
    sim.step(&q0).expect("step");
    let s1 = sim.sensors(0).expect("env 0");
    let m = model.total_mass_kg();
    for k in 0..3 {
        let got = s1.linear_momentum_world_kgmps[k] - s0.linear_momentum_world_kgmps[k];
        let expected = m * dv[k];
        assert!(
            (got - expected).abs() <= 0.05 * expected.abs(),
            "axis {k}: Δp {got} vs mΔv {expected}"
        );
    }
}

#[test]
fn momentum_is_conserved_in_free_flight_with_moving_joints() {
    let model = Arc::new(robots::themis().expect("themis loads"));
    let mut sim = BatchSim::new(model.clone(), free_flight_config(), 1, 5).expect("sim");
    // Give the robot some momentum, then drive the joints hard.
    sim.push(
        0,
        Push::Velocity {
            delta_linvel_world_mps: [0.2, 0.1, 0.0],
            delta_angvel_world_radps: [0.3, -0.2, 0.4],
        },
    )
    .expect("push");
    sim.step(&model.default_joint_pos_rad()).expect("step");
    let s0 = sim.sensors(0).expect("env 0").clone();
    let mut max_dl = 0.0f32;
    let mut max_dp = 0.0f32;
    for k in 0..200 {
        sim.step(&wiggle(&model, k as f32 * 0.005)).expect("step");
        let s = sim.sensors(0).expect("env 0");
        let dl: Vec<f32> = (0..3)
            .map(|i| {
                s.angular_momentum_com_world_kgm2ps[i] - s0.angular_momentum_com_world_kgm2ps[i]
            })
            .collect();
        let dp: Vec<f32> = (0..3)
            .map(|i| s.linear_momentum_world_kgmps[i] - s0.linear_momentum_world_kgmps[i])
            .collect();
        max_dl = max_dl.max(norm([dl[0], dl[1], dl[2]]));
        max_dp = max_dp.max(norm([dp[0], dp[1], dp[2]]));
    }
    let l0 = norm(s0.angular_momentum_com_world_kgm2ps);
    let p0 = norm(s0.linear_momentum_world_kgmps);
    assert!(l0 > 0.1, "initial angular momentum {l0}");
    assert!(
        max_dl <= 0.05 * l0,
        "centroidal angular momentum drifted by {max_dl} (|L0| = {l0})"
    );
    assert!(
        max_dp <= 0.02 * p0,
        "linear momentum drifted by {max_dp} (|p0| = {p0})"
    );
}

fn com_track(
    model: &Arc<mpcrl_sim::RobotModel>,
    cfg: SimConfig,
    amplitude: f32,
    steps: usize,
) -> (f32, Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut sim = BatchSim::new(model.clone(), cfg, 1, 6).expect("sim");
    let dt = sim.control_dt_secs();
    let mut coms = Vec::new();
    let mut vels = Vec::new();
    for k in 0..steps {
        let t = k as f32 * dt;
        let targets: Vec<f32> = model
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| j.default_pos_rad + amplitude * (6.0 * t + i as f32).sin())
            .collect();
        sim.step(&targets).expect("step");
        let s = sim.sensors(0).expect("env 0");
        coms.push(s.com_world_m);
        let m = s.total_mass_kg;
        vels.push(s.linear_momentum_world_kgmps.map(|p| p / m));
    }
    (dt, coms, vels)
}

/// Backward difference (x_k − x_{k−1}) / dt: rapier integrates positions semi-implicitly
/// (x⁺ = x + dt·v⁺), so it equals v_k up to the nonlinearity of rotations.
fn backward_difference(coms: &[[f32; 3]], dt: f32, k: usize) -> [f32; 3] {
    [0, 1, 2].map(|i| (coms[k][i] - coms[k - 1][i]) / dt)
}

#[test]
fn com_and_momentum_match_finite_differences_in_flight() {
    let model = Arc::new(robots::themis().expect("themis loads"));
    let cfg = SimConfig {
        ground: GroundConfig::None,
        decimation: 1,
        ..SimConfig::default()
    };
    let (dt, coms, vels) = com_track(&model, cfg, 0.4, 200);
    let mut worst = 0.0f32;
    for k in 1..coms.len() {
        let fd = backward_difference(&coms, dt, k);
        worst = worst.max(norm([
            fd[0] - vels[k][0],
            fd[1] - vels[k][1],
            fd[2] - vels[k][2],
        ]));
    }
    let peak = vels.iter().map(|v| norm(*v)).fold(0.0f32, f32::max);
    assert!(peak > 1.0, "free fall should reach > 1 m/s, got {peak}");
    assert!(
        worst <= 0.02 * peak,
        "CoM velocity vs finite difference: worst {worst} m/s (peak {peak})"
    );
    // Ballistic CoM: joint motion cannot change it; dv/dt = −g.
    let n = vels.len() - 1;
    let g_est = (vels[n][2] - vels[0][2]) / (n as f32 * dt);
    assert!(
        (g_est + 9.81).abs() < 0.02 * 9.81,
        "CoM acceleration {g_est}, expected −9.81"
    );
    assert!(
        (vels[n][0] - vels[0][0]).abs() < 0.01 && (vels[n][1] - vels[0][1]).abs() < 0.01,
        "horizontal CoM velocity changed"
    );
}

#[test]
fn com_velocity_matches_finite_differences_while_standing() {
    let model = Arc::new(robots::biped().expect("biped loads"));
    let cfg = SimConfig {
        decimation: 1,
        ..SimConfig::default()
    };
    let (dt, coms, vels) = com_track(&model, cfg, 0.08, 400);
    let (mut err2, mut v2) = (0.0f32, 0.0f32);
    for k in 100..coms.len() {
        let fd = backward_difference(&coms, dt, k);
        err2 += (0..3).map(|i| (fd[i] - vels[k][i]).powi(2)).sum::<f32>();
        v2 += (0..3).map(|i| vels[k][i].powi(2)).sum::<f32>();
    }
    let (err, v) = (err2.sqrt(), v2.sqrt());
    assert!(v > 0.05, "the motion is too small to test");
    assert!(err <= 0.1 * v, "RMS error {err} vs RMS CoM speed {v}");
}

#[test]
fn contact_forces_satisfy_newtons_law_under_a_horizontal_push() {
    // dp/dt = F_push + Σ F_contact + m g, checked per physics step (decimation 1): this fixes the
    // sign and size of the friction part of the contact wrench as well as the normal part.
    let model = Arc::new(robots::biped().expect("biped loads"));
    let cfg = SimConfig {
        decimation: 1,
        ..SimConfig::default()
    };
    let mut sim = BatchSim::new(model.clone(), cfg, 1, 8).expect("sim");
    let q0 = model.default_joint_pos_rad();
    for _ in 0..100 {
        sim.step(&q0).expect("settle");
    }
    let push = [30.0, -20.0, 0.0];
    sim.push(
        0,
        Push::Force {
            force_world_n: push,
            duration_secs: 1.0,
        },
    )
    .expect("push");
    let dt = sim.control_dt_secs();
    let mut prev = sim.sensors(0).expect("env").linear_momentum_world_kgmps;
    let (mut err2, mut f2) = (0.0f32, 0.0f32);
    let mut friction_sum = [0.0f32; 2];
    for k in 0..150 {
        sim.step(&q0).expect("step");
        let s = sim.sensors(0).expect("env");
        let p = s.linear_momentum_world_kgmps;
        let fc = s.total_foot_force_world_n();
        let g = [0.0, 0.0, -9.81 * s.total_mass_kg];
        if k >= 10 {
            for i in 0..3 {
                let lhs = (p[i] - prev[i]) / dt;
                let rhs = push[i] + fc[i] + g[i];
                err2 += (lhs - rhs).powi(2);
                f2 += fc[i].powi(2);
            }
            if k < 60 {
                friction_sum[0] += fc[0];
                friction_sum[1] += fc[1];
            }
        }
        prev = p;
    }
    let (err, f) = (err2.sqrt(), f2.sqrt());
    assert!(
        err <= 0.05 * f,
        "Newton's law residual {err} N vs contact force {f} N (RMS sums)"
    );
    assert!(
        friction_sum[0] < 0.0 && friction_sum[1] > 0.0,
        "friction must oppose the push: {friction_sum:?}"
    );
}
