//! The env's mirror maps (symmetry augmentation) against mirrored physics: two worlds start in
//! the same symmetric stand; one is driven by an asymmetric action sequence, the other by its
//! mirror image under the env's action map. The second world must then be the mirror image of
//! the first: joints by the same map, polar vectors (x, −y, z), axial vectors (−x, y, −z), feet
//! swapped. The mismatch that remains is rapier's own asymmetry (its constraint order breaks a
//! symmetric stand by ~0.01 rad/s in 0.5 s at 1 solver iteration), so the worlds run at 8
//! iterations and the test also checks that a mirror without the joint signs is far worse:
//! measured (0.5 s, 0.2-rad actions) biped 0.017 vs 4.2, Themis 0.15 vs 1.3, the largest
//! mismatch being the angular momentum in kg·m²/s.
use std::sync::Arc;

use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::rl::symmetry::SignedPermutation;
use mpcrl_learn::rl::vec_env::VecEnv;
use mpcrl_sim::{BatchSim, SimConfig};

fn env(task: &str) -> ManagerEnv {
    let a: Vec<String> = ["--env.scene.num-envs", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    ManagerEnv::new(&tasks::resolve(task, &a).unwrap()).unwrap()
}

const STEPS: usize = 25;
const AMPLITUDE: f32 = 0.2;

fn polar(v: [f32; 3]) -> [f32; 3] {
    [v[0], -v[1], v[2]]
}

fn axial(v: [f32; 3]) -> [f32; 3] {
    [-v[0], v[1], -v[2]]
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Largest mirror mismatch over 1 s (50 control steps) of asymmetric actions, with the action
/// map `map` applied to the second world and `check` to compare joints.
fn mirror_mismatch(
    model: Arc<mpcrl_sim::RobotModel>,
    map: &SignedPermutation,
    check: &SignedPermutation,
) -> f32 {
    let nj = model.joints.len();
    let mut sim = BatchSim::new(
        model,
        SimConfig {
            solver_iterations: 8,
            internal_pgs_iterations: 8,
            ..SimConfig::default()
        },
        2,
        5,
    )
    .unwrap();
    let mut parts = [0.0f32; 7];
    for k in 0..STEPS {
        let t = k as f32 * 0.02;
        // Different amplitude and phase per joint: nothing symmetric about it.
        let a0: Vec<f32> = (0..nj)
            .map(|j| AMPLITUDE * (6.0 * t + 0.9 * j as f32).sin() * (1.0 + 0.1 * j as f32))
            .collect();
        let a1 = map.apply_rows(&a0).unwrap();
        let actions: Vec<f32> = a0.iter().chain(a1.iter()).copied().collect();
        sim.step_actions(&actions).unwrap();
        let (s0, s1) = (sim.sensors(0).unwrap(), sim.sensors(1).unwrap());
        let q_m = check.apply_rows(&s0.joint_pos_rad).unwrap();
        let qd_m = check.apply_rows(&s0.joint_vel_radps).unwrap();
        // Feet swap; their world positions mirror through the x–z plane.
        let f0: Vec<f32> = s0
            .feet
            .iter()
            .rev()
            .flat_map(|f| polar(f.pos_world_m))
            .collect();
        let f1: Vec<f32> = s1.feet.iter().flat_map(|f| f.pos_world_m).collect();
        let diffs = [
            max_abs_diff(&q_m, &s1.joint_pos_rad),
            0.1 * max_abs_diff(&qd_m, &s1.joint_vel_radps),
            max_abs_diff(
                &axial(s0.base_angvel_body_radps),
                &s1.base_angvel_body_radps,
            ),
            max_abs_diff(
                &polar(s0.projected_gravity_body),
                &s1.projected_gravity_body,
            ),
            max_abs_diff(&polar(s0.base_linvel_body_mps), &s1.base_linvel_body_mps),
            max_abs_diff(
                &axial(s0.angular_momentum_com_world_kgm2ps),
                &s1.angular_momentum_com_world_kgm2ps,
            ),
            max_abs_diff(&f0, &f1),
        ];
        for (p, d) in parts.iter_mut().zip(diffs) {
            *p = p.max(d);
        }
    }
    let worst = parts.iter().copied().fold(0.0f32, f32::max);
    eprintln!("mismatch by quantity (q, q̇/10, ω, g, v, L, feet): {parts:?}");
    worst
}

fn check_robot(task: &str, tolerance: f32, min_ratio: f32) {
    let e = env(task);
    let sym = e.symmetry().unwrap();
    let spec = e.spec();
    sym.check_dims(
        spec.group("actor").unwrap().dim,
        spec.group("critic").unwrap().dim,
        spec.action_dim,
    )
    .unwrap();
    let model = e.sim().model().clone();
    let good = mirror_mismatch(model.clone(), &sym.actions, &sym.actions);
    assert!(good < tolerance, "{task}: mirrored worlds differ by {good}");
    // Without the signs (pure left-right swap) the roll and yaw joints push the other way.
    let n = sym.actions.dim();
    let unsigned = SignedPermutation::new(
        (0..n).map(|i| sym.actions.entry(i).unwrap().0).collect(),
        vec![1.0; n],
    )
    .unwrap();
    let bad = mirror_mismatch(model, &unsigned, &unsigned);
    eprintln!("{task}: mirror mismatch {good}, sign-less {bad}");
    assert!(
        bad > min_ratio * good.max(1e-3),
        "{task}: a sign-less mirror should break the symmetry ({bad} vs {good})"
    );
}

#[test]
fn biped_mirror_maps_match_mirrored_physics() {
    check_robot("Locomotion-Biped", 0.05, 20.0);
}

#[test]
fn themis_mirror_maps_match_mirrored_physics() {
    check_robot("Locomotion-Themis", 0.3, 5.0);
}

#[test]
fn mirror_of_the_actor_observation_is_an_involution_on_real_observations() {
    let e = env("MPC-Guided-Locomotion-Biped");
    let sym = e.symmetry().unwrap();
    let obs = e.observations("actor").unwrap().to_vec();
    let back = sym
        .actor_obs
        .apply_rows(&sym.actor_obs.apply_rows(&obs).unwrap())
        .unwrap();
    assert_eq!(back, obs);
    // The standing robot's observation: joints at the default pose are symmetric, gravity
    // points down; the mirrored command negates v_y and ω_z (layout: gyro 3, gravity 3,
    // q 12, q̇ 12, action 12, command 3, clock 2).
    let m = sym.actor_obs.apply_rows(&obs).unwrap();
    assert_eq!(m[42], obs[42]);
    assert_eq!(m[43], -obs[43]);
    assert_eq!(m[44], -obs[44]);
    assert_eq!(m[45], -obs[45]);
    assert_eq!(m[46], -obs[46]);
}
