//! Unit meshes the instanced shapes are scaled from: a cube `[-1, 1]³`, a unit sphere and a
//! unit cylinder along z from −1 to 1.

use bytemuck::{Pod, Zeroable};

/// One mesh vertex: position and outward normal in the mesh frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct MeshVertex {
    /// Position.
    pub position: [f32; 3],
    /// Unit outward normal.
    pub normal: [f32; 3],
}

/// An indexed triangle mesh (counter-clockwise front faces seen from outside).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<MeshVertex>,
    /// Triangle indices, three per triangle.
    pub indices: Vec<u32>,
}

impl Mesh {
    fn push(&mut self, position: [f32; 3], normal: [f32; 3]) -> u32 {
        let index = self.vertices.len() as u32;
        self.vertices.push(MeshVertex { position, normal });
        index
    }
}

/// The cube `[-1, 1]³` with flat-shaded faces (24 vertices, 12 triangles).
pub fn unit_cube() -> Mesh {
    let mut mesh = Mesh::default();
    // Each face: normal axis and sign; the two tangent axes (u, v) with u × v = normal.
    let faces: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
        ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
    ];
    for (n, u, v) in faces {
        let corner = |su: f32, sv: f32| {
            [
                n[0] + su * u[0] + sv * v[0],
                n[1] + su * u[1] + sv * v[1],
                n[2] + su * u[2] + sv * v[2],
            ]
        };
        let a = mesh.push(corner(-1.0, -1.0), n);
        let b = mesh.push(corner(1.0, -1.0), n);
        let c = mesh.push(corner(1.0, 1.0), n);
        let d = mesh.push(corner(-1.0, 1.0), n);
        mesh.indices.extend_from_slice(&[a, b, c, a, c, d]);
    }
    mesh
}

/// A unit UV sphere with `segments` around z and `rings` from pole to pole.
pub fn unit_sphere(segments: u32, rings: u32) -> Mesh {
    let segments = segments.max(3);
    let rings = rings.max(2);
    let mut mesh = Mesh::default();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        let (st, ct) = theta.sin_cos();
        for s in 0..=segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            let (sp, cp) = phi.sin_cos();
            let p = [st * cp, st * sp, ct];
            mesh.push(p, p);
        }
    }
    let stride = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * stride + s;
            let b = a + stride;
            mesh.indices
                .extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    mesh
}

/// A capsule with radius 1 and cap centres at z = ±1, in a form the vertex shader can stretch:
/// every normal is the unit-sphere direction and every position is `normal ± (0, 0, 1)` with the
/// sign of `position.z`, so a capsule of radius r and half height h is `normal * r ± (0, 0, h)`
/// with exact normals. `rings` is per hemisphere.
pub fn unit_capsule(segments: u32, rings: u32) -> Mesh {
    let segments = segments.max(3);
    let rings = rings.max(1);
    let mut mesh = Mesh::default();
    // Rows from the north pole to the equator on the top cap, then from the equator to the
    // south pole on the bottom cap; the two equator rows bound the cylindrical side.
    let mut rows: Vec<(f32, f32)> = (0..=rings)
        .map(|r| (std::f32::consts::FRAC_PI_2 * r as f32 / rings as f32, 1.0))
        .collect();
    rows.extend((0..=rings).map(|r| {
        (
            std::f32::consts::FRAC_PI_2 * (1.0 + r as f32 / rings as f32),
            -1.0,
        )
    }));
    for (theta, z_offset) in &rows {
        let (st, ct) = theta.sin_cos();
        for s in 0..=segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            let (sp, cp) = phi.sin_cos();
            let n = [st * cp, st * sp, ct];
            mesh.push([n[0], n[1], n[2] + z_offset], n);
        }
    }
    let stride = segments + 1;
    for r in 0..(rows.len() as u32 - 1) {
        for s in 0..segments {
            let a = r * stride + s;
            let b = a + stride;
            mesh.indices
                .extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    mesh
}

/// A unit cylinder (radius 1, z from −1 to 1) with flat caps and smooth sides.
pub fn unit_cylinder(segments: u32) -> Mesh {
    let segments = segments.max(3);
    let mut mesh = Mesh::default();
    // Sides.
    for s in 0..=segments {
        let phi = std::f32::consts::TAU * s as f32 / segments as f32;
        let (sp, cp) = phi.sin_cos();
        mesh.push([cp, sp, -1.0], [cp, sp, 0.0]);
        mesh.push([cp, sp, 1.0], [cp, sp, 0.0]);
    }
    for s in 0..segments {
        let a = 2 * s;
        mesh.indices
            .extend_from_slice(&[a, a + 2, a + 1, a + 1, a + 2, a + 3]);
    }
    // Caps.
    for (z, normal_z) in [(1.0f32, 1.0f32), (-1.0, -1.0)] {
        let centre = mesh.push([0.0, 0.0, z], [0.0, 0.0, normal_z]);
        let first = mesh.vertices.len() as u32;
        for s in 0..segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            let (sp, cp) = phi.sin_cos();
            mesh.push([cp, sp, z], [0.0, 0.0, normal_z]);
        }
        for s in 0..segments {
            let a = first + s;
            let b = first + (s + 1) % segments;
            if normal_z > 0.0 {
                mesh.indices.extend_from_slice(&[centre, a, b]);
            } else {
                mesh.indices.extend_from_slice(&[centre, b, a]);
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle's winding agrees with the stored normals (front faces face outward),
    /// checked against the geometric normal from the cross product.
    fn assert_outward(mesh: &Mesh) {
        for tri in mesh.indices.chunks(3) {
            let [a, b, c] = [tri[0], tri[1], tri[2]]
                .map(|i| glam::Vec3::from(mesh.vertices[i as usize].position));
            let n_geo = (b - a).cross(c - a);
            if n_geo.length() < 1e-6 {
                continue; // Degenerate pole triangles of the UV sphere.
            }
            let n_avg: glam::Vec3 = [tri[0], tri[1], tri[2]]
                .iter()
                .map(|&i| glam::Vec3::from(mesh.vertices[i as usize].normal))
                .sum();
            assert!(n_geo.dot(n_avg) > 0.0, "triangle {tri:?} winds inward");
        }
    }

    #[test]
    fn meshes_wind_outward_and_lie_on_the_unit_surfaces() {
        let cube = unit_cube();
        assert_eq!((cube.vertices.len(), cube.indices.len()), (24, 36));
        assert_outward(&cube);
        let sphere = unit_sphere(16, 8);
        assert_outward(&sphere);
        for v in &sphere.vertices {
            assert!((glam::Vec3::from(v.position).length() - 1.0).abs() < 1e-6);
        }
        let capsule = unit_capsule(12, 4);
        assert_outward(&capsule);
        for v in &capsule.vertices {
            let p = glam::Vec3::from(v.position);
            let n = glam::Vec3::from(v.normal);
            assert!(
                p.z.abs() >= 1.0 - 1e-6,
                "capsule vertex {p} has no cap side"
            );
            assert!((p - n - glam::Vec3::new(0.0, 0.0, p.z.signum())).length() < 1e-6);
        }
        let cyl = unit_cylinder(16);
        assert_outward(&cyl);
        for v in &cyl.vertices {
            let p = glam::Vec3::from(v.position);
            assert!(p.z.abs() <= 1.0 + 1e-6 && p.truncate().length() <= 1.0 + 1e-6);
        }
    }
}
