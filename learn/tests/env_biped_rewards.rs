//! The biped presets' reward terms at hand-built robot states: every term reaches its best value
//! when the robot tracks the command perfectly in its default pose, the biped's pose σ table
//! scores a walking posture as computed by hand, and play mode keeps the fall terminations
//! that the evaluation protocols count.
use mpcrl_learn::env::config::{LandmarkMode, RewardEntry, RewardTerm, TerminationTerm};
use mpcrl_learn::env::plan::Landmarks;
use mpcrl_learn::env::rewards::{RewardContext, term_value};
use mpcrl_learn::env::state::{FootHistory, FootState, JointInfo, RobotFrame};
use mpcrl_learn::env::tasks;

/// The biped's joints in action order (sim/models/biped12.xml).
const JOINTS: [&str; 12] = [
    "HIP_YAW_R",
    "HIP_ROLL_R",
    "HIP_PITCH_R",
    "KNEE_PITCH_R",
    "ANKLE_PITCH_R",
    "ANKLE_ROLL_R",
    "HIP_YAW_L",
    "HIP_ROLL_L",
    "HIP_PITCH_L",
    "KNEE_PITCH_L",
    "ANKLE_PITCH_L",
    "ANKLE_ROLL_L",
];

fn joints() -> JointInfo {
    JointInfo {
        names: JOINTS.iter().map(|s| s.to_string()).collect(),
        default_pos_rad: vec![
            0.0, 0.0, -0.3, 0.6, -0.3, 0.0, 0.0, 0.0, -0.3, 0.6, -0.3, 0.0,
        ],
        limits_rad: [
            [-0.8, 0.8],
            [-0.6, 0.6],
            [-1.8, 1.2],
            [0.0, 2.4],
            [-1.0, 1.0],
            [-0.6, 0.6],
        ]
        .repeat(2)
        .into_iter()
        .map(Some)
        .collect(),
    }
}

fn foot(y_m: f32) -> FootState {
    FootState {
        pos_m: [0.0, y_m, 0.0],
        vel_m_s: [0.0; 3],
        quat_xyzw: [0.0, 0.0, 0.0, 1.0],
        in_contact: true,
        force_n: [0.0, 0.0, 150.0],
    }
}

/// Upright at 0.98 m, moving with `lin_vel_world` (yaw 0, so body = world), default joints,
/// both feet flat on the ground 0.3 m apart and at rest.
fn frame(j: &JointInfo, lin_vel_world: [f32; 3]) -> RobotFrame {
    RobotFrame {
        base_pos_m: [0.0, 0.0, 0.98],
        base_quat_xyzw: [0.0, 0.0, 0.0, 1.0],
        base_lin_vel_world_m_s: lin_vel_world,
        base_ang_vel_world_rad_s: [0.0; 3],
        com_m: [0.0, 0.0, 0.9],
        com_vel_m_s: lin_vel_world,
        ang_mom_kgm2_s: [0.0; 3],
        joint_pos_rad: j.default_pos_rad.clone(),
        joint_vel_rad_s: vec![0.0; 12],
        feet: [foot(0.15), foot(-0.15)],
        illegal_contact: false,
    }
}

fn value(term: &RewardTerm, f: &RobotFrame, j: &JointInfo, command: [f32; 3]) -> f32 {
    value_at_phase(term, f, j, command, 0.0)
}

fn value_at_phase(
    term: &RewardTerm,
    f: &RobotFrame,
    j: &JointInfo,
    command: [f32; 3],
    phase_rad: f32,
) -> f32 {
    let landmarks = Landmarks {
        fractions: vec![0.0, 0.25, 0.5, 0.75, 1.0],
        alphas: vec![0.5, 0.25, 0.15, 0.07, 0.03],
    };
    let feet = [FootHistory {
        was_in_contact: true,
        ..FootHistory::default()
    }; 2];
    let action = [0.1f32; 12];
    let c = RewardContext {
        frame: f,
        feet: &feet,
        joints: j,
        command,
        // φ = 0 (the default): the reward clock wants both feet in stance (sin π, sin 0 < 0.5).
        phase_rad,
        action: &action,
        prev_action: &action,
        prev_ang_mom: [0.0; 3],
        step_dt_secs: 0.02,
        t_secs: 1.0,
        plans: None,
        mode: LandmarkMode::Plan,
        landmarks: &landmarks,
        inertia_inv: [[0.0; 3]; 3],
        ground_z_m: 0.0,
    };
    term_value(term, &c, &mut Vec::new())
}

#[test]
fn perfect_tracking_in_the_default_pose_reaches_every_term_maximum() {
    let cfg = tasks::resolve("Locomotion-Biped", &[]).unwrap();
    let j = joints();
    let command = [0.5, 0.2, 0.0];
    let f = frame(&j, [0.5, 0.2, 0.0]);
    // The best value of each term: 1 for the exp kernels and the gait match (both feet in
    // the desired stance), 0 for every penalty.
    let best = |kind: &str| match kind {
        "track_linear_velocity"
        | "track_angular_velocity"
        | "upright"
        | "pose"
        | "foot_gait"
        | "foot_flat_orientation" => 1.0,
        _ => 0.0,
    };
    let mut checked = 0;
    for (name, RewardEntry { term, weight }) in cfg.env.rewards.iter() {
        let v = value(term, &f, &j, command);
        let want = best(name);
        assert!(
            (v - want).abs() < 1e-6,
            "{name}: {v} at perfect tracking, best is {want} (weight {weight})"
        );
        checked += 1;
    }
    assert_eq!(checked, 16, "every Locomotion-Biped term checked");
    // And a tracking error lowers the tracking term by exp(−e²/0.25): 0.25 m/s short in v_x.
    let slow = frame(&j, [0.25, 0.2, 0.0]);
    let track = &cfg.env.rewards.get("track_linear_velocity").unwrap().term;
    let v = value(track, &slow, &j, command);
    assert!((v - (-0.0625f32 / 0.25).exp()).abs() < 1e-6, "{v}");
}

#[test]
fn biped_pose_sigma_scores_a_walking_posture_by_hand() {
    // Walking posture: hip pitch ±0.25 rad, both knees +0.3 rad, both ankle pitches −0.1 rad
    // from the default, at a walking command (regime 1).
    let j = joints();
    let mut f = frame(&j, [0.5, 0.0, 0.0]);
    for (q, d) in f.joint_pos_rad.iter_mut().zip([
        0.0, 0.0, 0.25, 0.3, -0.1, 0.0, 0.0, 0.0, -0.25, 0.3, -0.1, 0.0,
    ]) {
        *q += d;
    }
    let pose = |task: &str| {
        let cfg = tasks::resolve(task, &[]).unwrap();
        let term = cfg.env.rewards.get("pose").unwrap().term.clone();
        value(&term, &f, &j, [0.5, 0.0, 0.0])
    };
    // Biped σ (hip_pitch 0.3, knee 0.6, ankle 0.3): Σ(d/σ)² = 2·(0.25/0.3)² + 2·(0.3/0.6)²
    // + 2·(0.1/0.3)² = 1.388889 + 0.5 + 0.222222 = 2.111111; exp(−2.111111/12) = 0.838680.
    let biped = pose("Locomotion-Biped");
    assert!((biped - 0.838_680).abs() < 1e-4, "biped pose {biped}");
    assert_eq!(pose("MPC-Guided-Locomotion-Biped"), biped);
    // Themis σ (0.1, 0.35, 0.15): 2·6.25 + 2·0.734694 + 2·0.444444 = 14.858277;
    // exp(−14.858277/12) = 0.289898.
    let themis = pose("Locomotion-Themis");
    assert!((themis - 0.289_898).abs() < 1e-4, "themis pose {themis}");
}

#[test]
fn play_mode_keeps_the_fall_terminations_that_evaluation_counts() {
    for task in ["MPC-Guided-Locomotion-Biped", "Locomotion-Biped"] {
        let mut cfg = tasks::resolve(task, &[]).unwrap();
        tasks::to_play_mode(&mut cfg);
        assert!(!cfg.env.events.push_robot.enabled);
        let t = &cfg.env.terminations;
        assert!(
            matches!(
                t.get("fell_over"),
                Some(TerminationTerm::BadOrientation { .. })
            ),
            "{task}"
        );
        assert!(
            matches!(
                t.get("illegal_contact"),
                Some(TerminationTerm::IllegalContact { .. })
            ),
            "{task}"
        );
    }
}

#[test]
fn gait_reference_follows_the_swing_bump_of_each_leg_by_hand() {
    let j = joints();
    // The term with its defaults (not in the presets: README "Design decisions").
    let term = RewardTerm::GaitReference(Default::default());
    let walk = [0.5, 0.0, 0.0];
    let half_pi = std::f32::consts::FRAC_PI_2;
    let at_default = frame(&j, [0.5, 0.0, 0.0]);
    // φ = π/2: the right leg is mid-swing (bump sin φ = 1), the left in stance (sin(φ+π) < 0).
    // Its reference is hip −0.3, knee +0.6, ankle −0.3 from the default, so at the default
    // pose ‖q − q_ref‖ = √0.54 = 0.734847 and the value is exp(−0.734847/0.5) = 0.229996.
    let v = value_at_phase(&term, &at_default, &j, walk, half_pi);
    assert!(
        (v - 0.229_996).abs() < 1e-5,
        "right mid-swing at the default pose: {v}"
    );
    // The same fold on the right leg (indices 2–4) is exactly the reference: value 1.
    let mut folded = at_default.clone();
    for (i, d) in [(2, -0.3), (3, 0.6), (4, -0.3)] {
        folded.joint_pos_rad[i] += d;
    }
    let v = value_at_phase(&term, &folded, &j, walk, half_pi);
    assert!((v - 1.0).abs() < 1e-6, "right leg on its reference: {v}");
    // φ = 3π/2 swings the left leg instead: the right leg's fold and the left leg's missing
    // fold both count, ‖q − q_ref‖ = √1.08 = 1.039230, exp(−1.039230/0.5) = 0.125123.
    let v = value_at_phase(&term, &folded, &j, walk, 3.0 * half_pi);
    assert!(
        (v - 0.125_123).abs() < 1e-5,
        "right fold while the left swings: {v}"
    );
    // φ = π/6: bump sin(π/6) = 0.5, so the error at the default pose halves:
    // exp(−0.367423/0.5) = 0.479579.
    let v = value_at_phase(&term, &at_default, &j, walk, std::f32::consts::FRAC_PI_6);
    assert!((v - 0.479_579).abs() < 1e-5, "quarter swing: {v}");
    // A standing command references the default pose at any phase.
    let v = value_at_phase(&term, &at_default, &j, [0.0; 3], half_pi);
    assert!((v - 1.0).abs() < 1e-6, "standing: {v}");
}
