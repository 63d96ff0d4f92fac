//! MJCF import against hand-computed masses, inertias, axes and frames; error and warning paths.

use mpcrl_sim::{BodyJoint, MjcfError, ShapeKind, mjcf::parse_mjcf, robots};

const THEMIS_REFERENCE: &str = "../../shared/models/themis/themis_29dof.xml";

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

/// A small model exercising classes, childclass, degrees, euler, fromto, welded bodies,
/// fullinertia, actuator order and a keyframe.
const SMALL: &str = r#"<mujoco model="small">
  <compiler angle="degree"/>
  <default>
    <joint armature="0.02" damping="0.3"/>
    <default class="stiff">
      <joint armature="0.5"/>
      <position kp="80" kv="3" forcerange="-40 40"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint/>
      <inertial pos="0.1 0 0" mass="2" diaginertia="0.1 0.2 0.3"/>
      <body name="link" pos="0 0.2 0" euler="0 0 90" childclass="stiff">
        <joint name="j1" axis="0 0 2" range="-90 45"/>
        <inertial pos="0 0 -0.1" mass="1" fullinertia="0.01 0.02 0.03 0.001 0 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.05"/>
        <body name="tip" pos="0 0 -0.3">
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
          <site name="right_foot" pos="0 0 -0.05"/>
        </body>
      </body>
      <body name="other" pos="0 -0.2 0">
        <joint name="j2" axis="1 0 0"/>
        <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <geom type="box" size="0.1 0.2 0.3" rgba="1 0 0 1" group="3"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="j2" kp="10" kv="1"/>
    <position joint="j1" class="stiff"/>
  </actuator>
  <keyframe><key name="home" qpos="0 0 1 1 0 0 0 0.3 -0.2"/></keyframe>
</mujoco>"#;

#[test]
fn small_model_matches_hand_computed_values() {
    let m = parse_mjcf(SMALL, "small.xml").expect("small model parses");
    assert_eq!(m.bodies.len(), 3, "tip is welded into link");
    assert_eq!(m.bodies[1].welded_bodies, vec!["tip".to_string()]);
    // Actuator order: j2 first, then j1.
    assert_eq!(m.joint_names(), vec!["j2", "j1"]);
    let j1 = &m.joints[1];
    assert_eq!(j1.axis_body, [0.0, 0.0, 1.0], "axis normalised");
    let r = j1.range_rad.expect("range");
    assert!(
        close(r[0], -std::f32::consts::FRAC_PI_2, 1e-6)
            && close(r[1], std::f32::consts::FRAC_PI_4, 1e-6),
        "degrees → rad: {r:?}"
    );
    assert!(close(j1.armature_kgm2, 0.5, 1e-7), "childclass armature");
    assert!(
        close(j1.damping_nms_per_rad, 0.3, 1e-7),
        "inherited damping"
    );
    assert_eq!(
        (
            j1.pd.kp_nm_per_rad,
            j1.pd.kd_nms_per_rad,
            j1.pd.effort_limit_nm
        ),
        (80.0, 3.0, 40.0)
    );
    assert_eq!(
        (m.joints[0].pd.kp_nm_per_rad, m.joints[0].pd.kd_nms_per_rad),
        (10.0, 1.0)
    );
    assert!(
        close(j1.default_pos_rad, 0.3, 1e-7) && close(m.joints[0].default_pos_rad, -0.2, 1e-7),
        "keyframe in tree order"
    );
    // euler 0 0 90 deg: the link frame is the parent rotated +90° about z.
    let link = &m.bodies[1];
    let q = link.parent_from_body.rotation_xyzw;
    let s = std::f32::consts::FRAC_1_SQRT_2;
    assert!(close(q[2], s, 1e-6) && close(q[3], s, 1e-6), "quat {q:?}");
    // Link + welded tip: mass 1.5, CoM = (1·(0,0,−0.1) + 0.5·(0,0,−0.3)) / 1.5 = (0,0,−1/6).
    assert!(close(link.mass_kg, 1.5, 1e-6));
    assert!(
        close(link.com_body_m[2], -1.0 / 6.0, 1e-6),
        "com {:?}",
        link.com_body_m
    );
    // Ixx about the combined CoM: 0.01 + 1·(1/15)² + 0.001 + 0.5·(2/15)² = 0.01 + 0.004444 + 0.001 + 0.008889
    let ixx = 0.01 + (1.0f32 / 15.0).powi(2) + 0.001 + 0.5 * (2.0f32 / 15.0).powi(2);
    assert!(
        close(link.inertia_com_body_kgm2[0][0], ixx, 1e-6),
        "Ixx {}",
        link.inertia_com_body_kgm2[0][0]
    );
    assert!(
        close(link.inertia_com_body_kgm2[0][1], 0.001, 1e-7),
        "Ixy from fullinertia"
    );
    // Welded site moves into the link frame: (0, 0, −0.3 − 0.05).
    let site = &m.sites[m.foot_sites[0]];
    assert_eq!(site.body, 1);
    assert!(close(site.body_from_site.translation_m[2], -0.35, 1e-6));
    // fromto capsule: centre (0,0,−0.15), half length 0.15.
    let cap = &link.shapes[0];
    assert!(
        matches!(cap.kind, ShapeKind::Capsule { half_length_m, radius_m } if close(half_length_m, 0.15, 1e-6) && close(radius_m, 0.05, 1e-7))
    );
    assert!(close(cap.body_from_shape.translation_m[2], -0.15, 1e-6));
    // Group 3 geoms collide but are not drawn.
    let bx = &m.bodies[2].shapes[0];
    assert!(bx.collides && !bx.visual);
    assert!(matches!(m.bodies[0].joint, BodyJoint::Free));
    assert!(close(m.total_mass_kg(), 4.5, 1e-6));
}

#[test]
fn biped_masses_inertias_and_axes() {
    let m = robots::biped().expect("biped loads");
    assert_eq!(m.joints.len(), 12);
    assert_eq!(m.bodies.len(), 13);
    assert!(
        close(m.total_mass_kg(), 30.0, 1e-4),
        "total {}",
        m.total_mass_kg()
    );
    let pelvis = &m.bodies[0];
    // Box 0.2 × 0.3 × 0.16 m, 11.4 kg: Ixx = m (0.3² + 0.16²) / 12.
    assert!(close(pelvis.mass_kg, 11.4, 1e-5));
    assert!(close(
        pelvis.inertia_com_body_kgm2[0][0],
        11.4 * (0.09 + 0.0256) / 12.0,
        1e-5
    ));
    // Thigh: 4 kg rod of 0.4 m, radius 0.05: Ixx = m (3 r² + L²) / 12.
    let thigh = &m.bodies[m.body_index("thigh_R").expect("thigh")];
    assert!(close(
        thigh.inertia_com_body_kgm2[0][0],
        4.0 * (3.0 * 0.0025 + 0.16) / 12.0,
        1e-5
    ));
    assert!(close(thigh.com_body_m[2], -0.2, 1e-6));
    let axes: Vec<[f32; 3]> = m.joints.iter().take(6).map(|j| j.axis_body).collect();
    assert_eq!(
        axes,
        vec![
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0]
        ]
    );
    assert_eq!(m.joints[3].name, "KNEE_PITCH_R");
    assert!(close(m.joints[3].default_pos_rad, 0.4, 1e-6));
    assert_eq!(m.foot_sites.len(), 2);
    assert_eq!(m.sites[m.foot_sites[0]].name, "right_foot");
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

const SPEC_ORDER: [&str; 28] = [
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
    "SHOULDER_PITCH_R",
    "SHOULDER_ROLL_R",
    "SHOULDER_YAW_R",
    "ELBOW_PITCH_R",
    "ELBOW_YAW_R",
    "WRIST_PITCH_R",
    "WRIST_YAW_R",
    "SHOULDER_PITCH_L",
    "SHOULDER_ROLL_L",
    "SHOULDER_YAW_L",
    "ELBOW_PITCH_L",
    "ELBOW_YAW_L",
    "WRIST_PITCH_L",
    "WRIST_YAW_L",
    "HEAD_YAW",
    "HEAD_PITCH",
];

#[test]
fn themis_class_model_follows_the_spec() {
    let m = robots::themis().expect("themis loads");
    assert_eq!(m.joint_names(), SPEC_ORDER.to_vec());
    assert!(
        close(m.total_mass_kg(), 37.8, 0.05),
        "total {}",
        m.total_mass_kg()
    );
    let knee = &m.joints[3];
    assert_eq!(
        (
            knee.pd.kp_nm_per_rad,
            knee.pd.kd_nms_per_rad,
            knee.pd.effort_limit_nm
        ),
        (35.0, 8.0, 180.0)
    );
    assert!(close(knee.armature_kgm2, 0.1153, 1e-6));
    assert!(close(knee.default_pos_rad, 0.5, 1e-6));
    let foot = &m.sites[m.foot_sites[0]];
    assert_eq!(foot.name, "right_foot");
    assert_eq!(foot.body_from_site.translation_m, [0.05, 0.0, -0.06]);
    let foot_body = &m.bodies[foot.body];
    assert_eq!(
        foot_body
            .shapes
            .iter()
            .filter(|s| s.collides && matches!(s.kind, ShapeKind::Sphere { .. }))
            .count(),
        7
    );
    assert_eq!(m.hand_sites.len(), 2);
    assert!(m.imu_site.is_some());
}

#[test]
fn reference_themis_mjcf_imports() {
    let path = manifest_dir().join(THEMIS_REFERENCE);
    if !path.exists() {
        eprintln!("skipping: {} not present", path.display());
        return;
    }
    let m = robots::load_themis_reference(&path).expect("reference loads");
    assert_eq!(m.joint_names(), SPEC_ORDER.to_vec());
    // Explicit <inertial> masses sum to 37.79 kg (spec §3.1). Bodies without <inertial> get
    // their mass from geoms at MuJoCo's default density 1000 kg/m³: two hand spheres r = 0.04 and
    // fourteen sole spheres r = 0.005.
    let sphere = |r: f32| 1000.0 * 4.0 / 3.0 * std::f32::consts::PI * r * r * r;
    let expected = 37.7938 + 2.0 * sphere(0.04) + 14.0 * sphere(0.005);
    assert!(
        close(m.total_mass_kg(), expected, 1e-3),
        "total {} vs {}",
        m.total_mass_kg(),
        expected
    );
    assert!(
        close(expected, 38.34, 0.01),
        "matches the fork's 38.34 kg constant"
    );
    let base = &m.bodies[0];
    assert!(close(base.mass_kg, 12.72, 1e-5));
    // Every mesh geom (29 in the file) is replaced and warned about.
    let meshes = m
        .bodies
        .iter()
        .flat_map(|b| &b.shapes)
        .filter(|s| s.replaces_mesh.is_some())
        .count();
    assert_eq!(meshes, 29);
    assert_eq!(
        m.warnings
            .iter()
            .filter(|w| w.contains("not loaded"))
            .count(),
        29
    );
}

#[test]
fn missing_mesh_warns_and_becomes_a_primitive() {
    let xml = r#"<mujoco><worldbody><body name="b"><freejoint/>
        <inertial pos="0 0 0" mass="6" diaginertia="0.05 0.05 0.02"/>
        <geom name="shell" type="mesh" mesh="SHELL"/>
        </body></worldbody></mujoco>"#;
    let m = parse_mjcf(xml, "mesh.xml").expect("parses");
    assert_eq!(m.warnings.len(), 1);
    assert!(
        m.warnings[0].contains("mesh.xml:3") && m.warnings[0].contains("SHELL"),
        "{}",
        m.warnings[0]
    );
    let s = &m.bodies[0].shapes[0];
    assert_eq!(s.replaces_mesh.as_deref(), Some("SHELL"));
    assert!(s.visual && !s.collides);
    // Equivalent box: half x = sqrt(1.5 (Iyy + Izz − Ixx) / m) = sqrt(1.5 · 0.02 / 6).
    let ShapeKind::Box { half_extents_m } = s.kind else {
        panic!("expected a box, got {:?}", s.kind)
    };
    assert!(close(half_extents_m[0], (1.5f32 * 0.02 / 6.0).sqrt(), 1e-6));
    assert!(close(half_extents_m[2], (1.5f32 * 0.08 / 6.0).sqrt(), 1e-6));
}

#[test]
fn malformed_xml_reports_file_and_line() {
    let xml = "<mujoco>\n<worldbody>\n<body name=\"a\">\n</worldbody>\n</mujoco>";
    let err = parse_mjcf(xml, "broken.xml").expect_err("must fail");
    let MjcfError::Xml { ref file, line, .. } = err else {
        panic!("expected Xml error, got {err:?}")
    };
    assert_eq!(file, "broken.xml");
    assert_eq!(line, 4);
    assert!(err.to_string().starts_with("broken.xml:4:"), "{err}");
}

#[test]
fn bad_element_reports_element_and_line() {
    let xml = "<mujoco>\n<worldbody>\n<body name=\"a\">\n<freejoint/>\n<body name=\"b\">\n<joint name=\"k\" type=\"slide\"/>\n</body>\n</body>\n</worldbody>\n</mujoco>";
    let err = parse_mjcf(xml, "bad.xml").expect_err("must fail");
    let MjcfError::Element {
        ref element, line, ..
    } = err
    else {
        panic!("expected Element error, got {err:?}")
    };
    assert_eq!(element, "joint name=\"k\"");
    assert_eq!(line, 6);
    let text = err.to_string();
    assert!(
        text.contains("bad.xml:6") && text.contains("slide"),
        "{text}"
    );

    let xml2 = "<mujoco>\n<worldbody>\n<body>\n<inertial mass=\"abc\" diaginertia=\"1 1 1\"/>\n</body>\n</worldbody>\n</mujoco>";
    let err2 = parse_mjcf(xml2, "bad2.xml").expect_err("must fail");
    assert!(
        err2.to_string().contains("bad2.xml:4: <inertial>") && err2.to_string().contains("abc"),
        "{err2}"
    );
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
