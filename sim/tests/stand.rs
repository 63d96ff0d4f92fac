//! Standing under PD (5 s, root height within 2 cm) and static contact-force balance.

use std::sync::Arc;

use mpcrl_sim::{BatchSim, RobotModel, SimConfig, robots};

/// Path of the reference Themis MJCF from the project root (tests run in `sim/`).
const THEMIS_REFERENCE: &str = "../../shared/models/themis/themis_29dof.xml";

/// The spec's RL gains (ankle kp 20 N·m/rad) cannot hold a passive stand: an inverted pendulum
/// needs ankle stiffness above m·g·h ≈ 38 kg · 9.81 · 0.9 m / 2 ≈ 170 N·m/rad per ankle.
/// Stand tests therefore scale kp by 20 (and kd by √20), giving ankles 400 N·m/rad.
fn stand_gains(model: &mut RobotModel) {
    for j in &mut model.joints {
        j.pd.kp_nm_per_rad *= 20.0;
        j.pd.kd_nms_per_rad *= 20f32.sqrt();
        j.pd.effort_limit_nm = j.pd.effort_limit_nm.max(300.0);
    }
}

struct StandResult {
    z0: f32,
    max_dz: f32,
    max_dxy: f32,
    max_tilt: f32,
    force_ratio: f32,
}

fn stand(model: RobotModel, seconds: f32) -> StandResult {
    stand_with(model, SimConfig::default(), seconds)
}

fn stand_with(model: RobotModel, config: SimConfig, seconds: f32) -> StandResult {
    let model = Arc::new(model);
    let mut sim = BatchSim::new(model.clone(), config, 1, 11).expect("sim builds");
    let q0 = model.default_joint_pos_rad();
    let s0 = sim.sensors(0).expect("env 0").clone();
    let steps = (seconds / sim.control_dt_secs()).round() as usize;
    let (mut max_dz, mut max_dxy, mut max_tilt) = (0.0f32, 0.0f32, 0.0f32);
    for _ in 0..steps {
        sim.step(&q0).expect("step");
        let s = sim.sensors(0).expect("env 0");
        max_dz = max_dz.max((s.base_pos_world_m[2] - s0.base_pos_world_m[2]).abs());
        for (f, f0) in s.feet.iter().zip(&s0.feet) {
            let dx = f.pos_world_m[0] - f0.pos_world_m[0];
            let dy = f.pos_world_m[1] - f0.pos_world_m[1];
            max_dxy = max_dxy.max((dx * dx + dy * dy).sqrt());
        }
        max_tilt = max_tilt.max(s.tilt_rad());
    }
    let s = sim.sensors(0).expect("env 0");
    let fz = s.total_foot_force_world_n()[2];
    StandResult {
        z0: s0.base_pos_world_m[2],
        max_dz,
        max_dxy,
        max_tilt,
        force_ratio: fz / (s.total_mass_kg * 9.81),
    }
}

fn check(name: &str, r: &StandResult) {
    eprintln!(
        "{name}: z0 {:.4} m, max |dz| {:.4} m, max foot slide {:.4} m, max tilt {:.3} rad, sum Fz / mg {:.4}",
        r.z0, r.max_dz, r.max_dxy, r.max_tilt, r.force_ratio
    );
    assert!(
        r.max_dz <= 0.02,
        "{name}: root height moved {} m (> 2 cm)",
        r.max_dz
    );
    assert!(r.max_tilt <= 0.1, "{name}: base tilted {} rad", r.max_tilt);
    assert!(r.max_dxy <= 0.02, "{name}: feet slid {} m", r.max_dxy);
    assert!(
        (r.force_ratio - 1.0).abs() <= 0.02,
        "{name}: feet carry {} × m·g at rest",
        r.force_ratio
    );
}

#[test]
fn biped_stands_for_5_s_with_its_own_gains() {
    let r = stand(robots::biped().expect("biped loads"), 5.0);
    check("biped", &r);
    assert!((r.z0 - 0.984).abs() < 0.01, "biped root starts at {}", r.z0);
}

#[test]
fn themis_class_stands_for_5_s() {
    let mut m = robots::themis().expect("themis loads");
    stand_gains(&mut m);
    let r = stand(m, 5.0);
    check("themis28", &r);
    assert!(
        (r.z0 - 1.17).abs() < 0.01,
        "standing root height {} (spec 1.17 m)",
        r.z0
    );
}

#[test]
fn reference_themis_mjcf_stands_for_5_s() {
    let path = manifest_dir().join(THEMIS_REFERENCE);
    if !path.exists() {
        eprintln!("skipping: {} not present", path.display());
        return;
    }
    let mut m = robots::load_themis_reference(&path).expect("reference Themis loads");
    stand_gains(&mut m);
    let r = stand(m, 5.0);
    check("themis reference", &r);
    assert!(
        (r.z0 - 1.17).abs() < 0.01,
        "standing root height {} (spec 1.17 m)",
        r.z0
    );
}

#[test]
fn biped_stands_for_5_s_with_impulse_joints() {
    let r = stand_with(
        robots::biped().expect("biped loads"),
        SimConfig::default().impulse_joints(),
        5.0,
    );
    check("biped, impulse joints", &r);
    assert!((r.z0 - 0.984).abs() < 0.01, "biped root starts at {}", r.z0);
}

#[test]
fn themis_class_stands_for_5_s_with_impulse_joints() {
    let mut m = robots::themis().expect("themis loads");
    stand_gains(&mut m);
    let r = stand_with(m, SimConfig::default().impulse_joints(), 5.0);
    check("themis28, impulse joints", &r);
}

/// The biped tasks step physics at 100 Hz (dt 0.01 s, decimation 2: the same 50-Hz control);
/// the stand and the static force balance must hold there too.
#[test]
fn biped_stands_for_5_s_at_100_hz_physics() {
    let config = SimConfig {
        physics_dt_secs: 0.01,
        decimation: 2,
        ..SimConfig::default()
    };
    let r = stand_with(robots::biped().expect("biped loads"), config, 5.0);
    check("biped, 100 Hz physics", &r);
    assert!((r.z0 - 0.984).abs() < 0.01, "biped root starts at {}", r.z0);
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
