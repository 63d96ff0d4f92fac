//! The left–right mirror of the manager-based envs, for symmetry augmentation
//! ([`crate::rl::symmetry`]).
//!
//! The mirror is the reflection of the whole world through the world x–z plane (y → −y). The
//! ground is flat and the physics is symmetric under it, so a mirrored episode is as likely as
//! the original. Under that reflection:
//!
//! | quantity | mirror |
//! |---|---|
//! | polar vectors (base linear velocity, gravity in the base frame, CoM reference, contact forces) | (x, −y, z) |
//! | axial vectors (angular velocity, angular momentum) | (−x, y, −z) |
//! | velocity command (v_x, v_y, ω_z) | (v_x, −v_y, −ω_z) |
//! | gait clock (sin φ, cos φ) | φ + π: the legs swap roles, (−sin φ, −cos φ) |
//! | per-foot values (left, right) | swapped |
//! | joints | `_L` ↔ `_R` partners; the sign follows from the axes (below) |
//!
//! A hinge about axis a by angle θ reflects into a hinge about R·a by −θ (R = diag(1, −1, 1)).
//! If the partner's axis is R·a (roll and yaw joints, axes x and z) the mirrored angle is −θ;
//! if it is −R·a (pitch joints, axis y) it is +θ. Joints without a side (a head yaw) are their
//! own partner. Axes are read in the child-body frames, so paired bodies must be mirror images
//! with frames parallel to the base at the default pose (true of both shipped robots; the test
//! `env_mirror_symmetry.rs` checks the maps against mirrored physics).
//!
//! The gait clock's mirror uses the clock's convention that the two feet are half a period
//! apart, and the rule that a walk starting with v_y < 0 starts at φ = π (`gait.rs`).
use super::config::ObsKind;
use crate::rl::symmetry::SignedPermutation;

/// The partner name of a joint (`…_L` ↔ `…_R`, `left` ↔ `right`), or `None` for a joint
/// without a side.
pub fn partner_name(name: &str) -> Option<String> {
    for (a, b) in [("_L", "_R"), ("_R", "_L"), ("_l", "_r"), ("_r", "_l")] {
        if let Some(stem) = name.strip_suffix(a) {
            return Some(format!("{stem}{b}"));
        }
    }
    for (a, b) in [
        ("left", "right"),
        ("right", "left"),
        ("Left", "Right"),
        ("Right", "Left"),
    ] {
        if name.contains(a) {
            return Some(name.replacen(a, b, 1));
        }
    }
    None
}

fn close(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() < 1e-4)
}

fn unit(a: [f32; 3]) -> [f32; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if n > 0.0 {
        [a[0] / n, a[1] / n, a[2] / n]
    } else {
        a
    }
}

/// The mirror of the joint vector (positions, velocities or actions, in joint order), from the
/// joints' names and axes; the error names the joint whose partner is missing or whose axis is
/// not the mirror image of its partner's.
pub fn joint_mirror(names: &[String], axes: &[[f32; 3]]) -> Result<SignedPermutation, String> {
    if names.len() != axes.len() {
        return Err(format!(
            "{} joint names but {} axes",
            names.len(),
            axes.len()
        ));
    }
    let mut src = Vec::with_capacity(names.len());
    let mut sign = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let j = match partner_name(name) {
            Some(p) => names
                .iter()
                .position(|n| *n == p)
                .ok_or_else(|| format!("joint `{name}` has no mirror partner `{p}`"))?,
            None => i,
        };
        let a = unit(axes[i]);
        let b = unit(axes[j]);
        let reflected = [a[0], -a[1], a[2]];
        let s = if close(b, reflected) {
            -1.0
        } else if close(b, [-reflected[0], -reflected[1], -reflected[2]]) {
            1.0
        } else {
            return Err(format!(
                "joint `{}` axis {:?} is not the mirror image of joint `{name}` axis {:?} (expected ±{:?})",
                names[j], axes[j], axes[i], reflected
            ));
        };
        src.push(j);
        sign.push(s);
    }
    SignedPermutation::new(src, sign).map_err(|e| e.to_string())
}

fn fixed(src: &[usize], sign: &[f32]) -> SignedPermutation {
    // The tables below are signed involutions by construction; the identity is never reached.
    SignedPermutation::new(src.to_vec(), sign.to_vec())
        .unwrap_or_else(|_| SignedPermutation::identity(src.len()))
}

/// The mirror of one observation term.
pub fn term_mirror(kind: ObsKind, joints: &SignedPermutation) -> SignedPermutation {
    const POLAR: [f32; 3] = [1.0, -1.0, 1.0];
    const AXIAL: [f32; 3] = [-1.0, 1.0, -1.0];
    match kind {
        ObsKind::BaseLinVel | ObsKind::ProjectedGravity | ObsKind::MpcComRef => {
            fixed(&[0, 1, 2], &POLAR)
        }
        ObsKind::BaseAngVel | ObsKind::MpcKRef => fixed(&[0, 1, 2], &AXIAL),
        ObsKind::VelocityCommand => fixed(&[0, 1, 2], &[1.0, -1.0, -1.0]),
        ObsKind::JointPosRel | ObsKind::JointVel | ObsKind::LastAction => joints.clone(),
        ObsKind::GaitClock => fixed(&[0, 1], &[-1.0, -1.0]),
        ObsKind::FootHeight | ObsKind::FootAirTime | ObsKind::FootContact => {
            fixed(&[1, 0], &[1.0, 1.0])
        }
        ObsKind::FootContactForce => fixed(&[3, 4, 5, 0, 1, 2], &[1.0, -1.0, 1.0, 1.0, -1.0, 1.0]),
    }
}

/// The mirror of an observation group made of `kinds` in order.
pub fn group_mirror(
    kinds: impl IntoIterator<Item = ObsKind>,
    joints: &SignedPermutation,
) -> SignedPermutation {
    let parts: Vec<SignedPermutation> = kinds.into_iter().map(|k| term_mirror(k, joints)).collect();
    SignedPermutation::concat(&parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partners_and_signs_of_a_leg() {
        let names: Vec<String> = [
            "HIP_YAW_L",
            "HIP_PITCH_L",
            "HIP_YAW_R",
            "HIP_PITCH_R",
            "HEAD_YAW",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let axes = [
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let m = joint_mirror(&names, &axes).unwrap();
        // Hand-derived: yaw flips and swaps, pitch swaps, the head yaw flips in place.
        let y = m.apply_rows(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(y, vec![-3.0, 4.0, -1.0, 2.0, -5.0]);
        // A partner whose pitch axis points the other way keeps the sign convention physical.
        let axes2 = [
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let m2 = joint_mirror(&names, &axes2).unwrap();
        assert_eq!(
            m2.apply_rows(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap(),
            vec![-3.0, -4.0, -1.0, -2.0, -5.0]
        );
    }

    #[test]
    fn missing_partner_and_skew_axes_are_named() {
        let names: Vec<String> = ["KNEE_L".to_string()].to_vec();
        let e = joint_mirror(&names, &[[0.0, 1.0, 0.0]]).unwrap_err();
        assert!(e.contains("KNEE_R"), "{e}");
        let names: Vec<String> = ["A_L".to_string(), "A_R".to_string()].to_vec();
        let e = joint_mirror(&names, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).unwrap_err();
        assert!(e.contains("A_R") && e.contains("mirror image"), "{e}");
    }

    #[test]
    fn command_clock_and_feet_mirror_by_hand() {
        let joints = SignedPermutation::identity(0);
        let m = group_mirror(
            [
                ObsKind::VelocityCommand,
                ObsKind::GaitClock,
                ObsKind::FootContactForce,
            ],
            &joints,
        );
        let x = [0.5, 0.2, 0.3, 0.6, 0.8, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let y = m.apply_rows(&x).unwrap();
        assert_eq!(
            y,
            vec![0.5, -0.2, -0.3, -0.6, -0.8, 4.0, -5.0, 6.0, 1.0, -2.0, 3.0]
        );
        // φ + π on the clock itself.
        let phi: f32 = 0.7;
        let shifted = phi + std::f32::consts::PI;
        assert!(
            (-phi.sin() - shifted.sin()).abs() < 1e-6 && (-phi.cos() - shifted.cos()).abs() < 1e-6
        );
    }
}
