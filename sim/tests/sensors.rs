//! Sensor frames against finite differences of the base pose and hand-written quaternion math.

use std::sync::Arc;

use mpcrl_sim::{BatchSim, GroundConfig, Push, SimConfig, robots};

/// Rotates `v` by the inverse of the unit quaternion `q = [x, y, z, w]` (written out by hand).
fn rotate_inv(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    let (x, y, z, w) = (-q[0], -q[1], -q[2], q[3]);
    // v' = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z)
    let u = [x, y, z];
    let cross = |a: [f32; 3], b: [f32; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let uv = cross(u, v);
    let uuv = cross(u, uv);
    [0, 1, 2].map(|i| v[i] + 2.0 * w * uv[i] + 2.0 * uuv[i])
}

/// Angular velocity (world) from two successive orientations: 2 · vec(q₁ q₀*) / dt.
fn angvel_from_quats(q0: [f32; 4], q1: [f32; 4], dt: f32) -> [f32; 3] {
    let c = [-q0[0], -q0[1], -q0[2], q0[3]];
    let (x1, y1, z1, w1) = (q1[0], q1[1], q1[2], q1[3]);
    let (x2, y2, z2, w2) = (c[0], c[1], c[2], c[3]);
    let x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2;
    let y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2;
    let z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2;
    let w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2;
    let s = if w < 0.0 { -2.0 } else { 2.0 };
    [x * s / dt, y * s / dt, z * s / dt]
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn base_velocities_and_gravity_match_pose_differences() {
    let model = Arc::new(robots::biped().expect("biped"));
    let cfg = SimConfig {
        ground: GroundConfig::None,
        gravity_mps2: 0.0,
        decimation: 1,
        ..SimConfig::default()
    };
    let mut sim = BatchSim::new(model.clone(), cfg, 1, 3).expect("sim");
    sim.push(
        0,
        Push::Velocity {
            delta_linvel_world_mps: [0.4, -0.2, 0.3],
            delta_angvel_world_radps: [1.5, -0.8, 2.0],
        },
    )
    .expect("push");
    let dt = sim.control_dt_secs();
    let q0 = model.default_joint_pos_rad();
    let mut prev = sim.sensors(0).expect("env").clone();
    let (mut worst_v, mut worst_w, mut peak_w) = (0.0f32, 0.0f32, 0.0f32);
    for k in 0..120 {
        sim.step(&q0).expect("step");
        let s = sim.sensors(0).expect("env").clone();
        // Projected gravity and body-frame velocities are the world vectors in base axes.
        let g = rotate_inv(s.base_quat_world_xyzw, [0.0, 0.0, -1.0]);
        assert!(
            dist(g, s.projected_gravity_body) < 1e-5,
            "projected gravity {:?} vs {g:?}",
            s.projected_gravity_body
        );
        let vb = rotate_inv(s.base_quat_world_xyzw, s.base_linvel_world_mps);
        assert!(dist(vb, s.base_linvel_body_mps) < 1e-4);
        let wb = rotate_inv(s.base_quat_world_xyzw, s.base_angvel_world_radps);
        assert!(dist(wb, s.base_angvel_body_radps) < 1e-4);
        assert!(
            dist(s.imu_angvel_radps, s.base_angvel_body_radps) < 1e-4,
            "IMU site sits on the base with identity rotation"
        );
        if k > 0 {
            let v_fd = [0, 1, 2].map(|i| (s.base_pos_world_m[i] - prev.base_pos_world_m[i]) / dt);
            worst_v = worst_v.max(dist(v_fd, s.base_linvel_world_mps));
            let w_fd = angvel_from_quats(prev.base_quat_world_xyzw, s.base_quat_world_xyzw, dt);
            worst_w = worst_w.max(dist(w_fd, s.base_angvel_world_radps));
            peak_w = peak_w.max(dist(s.base_angvel_world_radps, [0.0; 3]));
        }
        prev = s;
    }
    assert!(peak_w > 1.0, "the base should spin (peak {peak_w} rad/s)");
    assert!(
        worst_v < 0.02,
        "base origin velocity vs position difference: worst {worst_v} m/s"
    );
    assert!(
        worst_w < 0.03 * peak_w,
        "angular velocity vs quaternion difference: worst {worst_w} rad/s (peak {peak_w})"
    );
}

#[test]
fn joint_torque_is_the_clipped_pd_law() {
    let model = Arc::new(robots::biped().expect("biped"));
    let mut sim = BatchSim::new(model.clone(), SimConfig::default(), 1, 3).expect("sim");
    let targets: Vec<f32> = model
        .default_joint_pos_rad()
        .iter()
        .enumerate()
        .map(|(i, q)| q + if i % 2 == 0 { 2.0 } else { 0.05 })
        .collect();
    sim.step(&targets).expect("step");
    let s = sim.sensors(0).expect("env");
    for (i, j) in model.joints.iter().enumerate() {
        let g = j.pd;
        let tau = (g.kp_nm_per_rad * (targets[i] - s.joint_pos_rad[i])
            - g.kd_nms_per_rad * s.joint_vel_radps[i])
            .clamp(-g.effort_limit_nm, g.effort_limit_nm);
        assert!(
            (s.joint_torque_nm[i] - tau).abs() < 1e-3,
            "{}: {} vs {tau}",
            j.name,
            s.joint_torque_nm[i]
        );
        assert!(s.joint_torque_nm[i].abs() <= g.effort_limit_nm + 1e-3);
    }
    assert!(
        s.joint_torque_nm.iter().any(|t| t.abs() >= 299.9),
        "a 2 rad error saturates at the 300 N·m limit"
    );
}
