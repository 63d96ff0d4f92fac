//! Small math helpers shared by the model, loader and world (f32, right-handed, z up).

use rapier3d::math::{Pose, Rotation, Vector};

/// A rigid transform `a_from_b`: maps points in frame `b` to frame `a`.
///
/// Plain arrays keep the public API free of any linear-algebra crate; the quaternion is
/// stored `[x, y, z, w]` (the layout of `glam::Quat::from_xyzw`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose3 {
    /// Translation of frame `b`'s origin, expressed in frame `a`, metres.
    pub translation_m: [f32; 3],
    /// Rotation `a_from_b` as a unit quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f32; 4],
}

impl Default for Pose3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose3 {
    /// The identity transform.
    pub const IDENTITY: Pose3 = Pose3 {
        translation_m: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };

    /// Applies the transform to a point given in frame `b`, returning it in frame `a`.
    pub fn transform_point(&self, p: [f32; 3]) -> [f32; 3] {
        to_arr(to_pose(self) * Vector::from(p))
    }

    /// Rotates a vector given in frame `b` into frame `a` (no translation).
    pub fn rotate_vector(&self, v: [f32; 3]) -> [f32; 3] {
        to_arr(to_quat(self.rotation_xyzw) * Vector::from(v))
    }

    /// Composition `self * rhs` (`a_from_b * b_from_c = a_from_c`).
    pub fn compose(&self, rhs: &Pose3) -> Pose3 {
        from_pose(&(to_pose(self) * to_pose(rhs)))
    }

    /// The inverse transform `b_from_a`.
    pub fn inverse(&self) -> Pose3 {
        from_pose(&to_pose(self).inverse())
    }
}

/// Converts to rapier's pose type.
pub(crate) fn to_pose(p: &Pose3) -> Pose {
    Pose::from_parts(Vector::from(p.translation_m), to_quat(p.rotation_xyzw))
}

/// Converts from rapier's pose type.
pub(crate) fn from_pose(p: &Pose) -> Pose3 {
    Pose3 {
        translation_m: to_arr(p.translation),
        rotation_xyzw: p.rotation.to_array(),
    }
}

/// `[x, y, z, w]` to a normalised rotation (identity if the input has zero norm).
pub(crate) fn to_quat(q: [f32; 4]) -> Rotation {
    let r = Rotation::from_xyzw(q[0], q[1], q[2], q[3]);
    let n = r.length();
    if n > 0.0 && n.is_finite() {
        r / n
    } else {
        Rotation::IDENTITY
    }
}

/// Vector to array.
pub(crate) fn to_arr(v: Vector) -> [f32; 3] {
    [v.x, v.y, v.z]
}

/// 3×3 symmetric matrix stored row-major, used for inertia tensors (kg·m²).
pub type Mat3x3 = [[f32; 3]; 3];

/// Rotates an inertia tensor: `R I Rᵀ`.
pub(crate) fn rotate_inertia(r: Rotation, i: &Mat3x3) -> Mat3x3 {
    let m = rapier3d::math::Matrix::from_quat(r);
    let im = mat_from(i);
    mat_to(&(m * im * m.transpose()))
}

/// Array matrix (row-major) to glam matrix.
pub(crate) fn mat_from(i: &Mat3x3) -> rapier3d::math::Matrix {
    // glam is column-major: column j = (i[0][j], i[1][j], i[2][j]).
    rapier3d::math::Matrix::from_cols(
        Vector::new(i[0][0], i[1][0], i[2][0]),
        Vector::new(i[0][1], i[1][1], i[2][1]),
        Vector::new(i[0][2], i[1][2], i[2][2]),
    )
}

/// Glam matrix to array matrix (row-major).
pub(crate) fn mat_to(m: &rapier3d::math::Matrix) -> Mat3x3 {
    let c = [m.x_axis, m.y_axis, m.z_axis];
    let mut out = [[0.0; 3]; 3];
    for (j, col) in c.iter().enumerate() {
        let col = to_arr(*col);
        for (row, v) in out.iter_mut().zip(col) {
            row[j] = v;
        }
    }
    out
}

/// Parallel-axis term `m (|d|² 1 − d dᵀ)` for a point mass at offset `d`.
pub(crate) fn parallel_axis(mass_kg: f32, d: [f32; 3]) -> Mat3x3 {
    let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            let delta = if r == c { dd } else { 0.0 };
            *v = mass_kg * (delta - d[r] * d[c]);
        }
    }
    out
}

/// Element-wise sum of two matrices.
pub(crate) fn mat_add(a: &Mat3x3, b: &Mat3x3) -> Mat3x3 {
    let mut out = *a;
    for (ro, rb) in out.iter_mut().zip(b) {
        for (o, v) in ro.iter_mut().zip(rb) {
            *o += v;
        }
    }
    out
}
