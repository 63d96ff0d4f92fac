//! Small 3-D helpers on plain arrays (quaternions are `[x, y, z, w]`, as in `mpcrl-sim`).

/// a + b.
pub fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// a − b.
pub fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// s·a.
pub fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// a·b.
pub fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// ‖a‖².
pub fn norm_sq(a: [f32; 3]) -> f32 {
    dot(a, a)
}
/// a × b.
pub fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// (1−t)·a + t·b.
pub fn lerp(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Rotates `v` by the unit quaternion `q = [x, y, z, w]`.
pub fn quat_rotate(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    let u = [q[0], q[1], q[2]];
    let w = q[3];
    let t = scale(cross(u, v), 2.0);
    add(add(v, scale(t, w)), cross(u, t))
}

/// Rotates `v` by the inverse of `q`.
pub fn quat_rotate_inv(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    quat_rotate([-q[0], -q[1], -q[2], q[3]], v)
}

/// Yaw (rotation about world z) of `q`.
pub fn yaw_of(q: [f32; 4]) -> f32 {
    let [x, y, z, w] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Quaternion of a rotation by `yaw` about world z.
pub fn quat_from_yaw(yaw: f32) -> [f32; 4] {
    let h = 0.5 * yaw;
    [0.0, 0.0, h.sin(), h.cos()]
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let two_pi = 2.0 * std::f32::consts::PI;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f32::consts::PI {
        r -= two_pi;
    }
    r
}

/// Rotates body-frame planar velocity (vx, vy) to world by yaw ψ.
pub fn rotate_z(yaw: f32, v: [f32; 2]) -> [f32; 2] {
    let (s, c) = yaw.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_rotation_matches_hand_values() {
        // 90° about z maps x to y.
        let q = quat_from_yaw(std::f32::consts::FRAC_PI_2);
        let r = quat_rotate(q, [1.0, 0.0, 0.0]);
        assert!((r[0]).abs() < 1e-6 && (r[1] - 1.0).abs() < 1e-6 && r[2].abs() < 1e-6);
        let back = quat_rotate_inv(q, r);
        assert!((back[0] - 1.0).abs() < 1e-6);
        assert!((yaw_of(q) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert!((wrap_angle(3.0 * std::f32::consts::PI) - std::f32::consts::PI).abs() < 1e-5);
    }
}
