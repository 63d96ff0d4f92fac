//! MJCF loader: bodies, inertials, hinge/ball/free joints, primitive geoms, sites, position
//! actuators, default classes and a `home` keyframe.
//!
//! Mesh geoms are never silently dropped: each becomes a visual-only box sized from the body's
//! inertia (the box whose inertia equals the body's, about the body's CoM), with collisions off,
//! and a warning is logged and stored in [`RobotModel::warnings`].

use std::collections::HashMap;
use std::path::Path;

use roxmltree::{Document, Node};

use crate::error::MjcfError;
use crate::math::{Mat3x3, Pose3, mat_add, parallel_axis, rotate_inertia, to_quat};
use crate::model::{
    BodyJoint, BodyModel, JointModel, PdGains, RobotModel, ShapeKind, ShapeModel, SiteModel,
};

/// Torque limit used for position actuators without a `forcerange`, N·m ("unlimited").
pub const UNLIMITED_EFFORT_NM: f32 = 1.0e9;

/// Loads an MJCF file from disk.
pub fn load_mjcf_file(path: impl AsRef<Path>) -> Result<RobotModel, MjcfError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| MjcfError::Io {
        file: file.clone(),
        source,
    })?;
    parse_mjcf(&text, &file)
}

/// Parses MJCF text; `file` labels the source in errors and warnings.
pub fn parse_mjcf(xml: &str, file: &str) -> Result<RobotModel, MjcfError> {
    let doc = Document::parse(xml).map_err(|e| {
        let pos = e.pos();
        MjcfError::Xml {
            file: file.to_string(),
            line: pos.row,
            column: pos.col,
            message: e.to_string(),
        }
    })?;
    let mut p = Parser {
        doc: &doc,
        file,
        classes: HashMap::new(),
        degrees: true,
        eulerseq: *b"xyz",
        warnings: Vec::new(),
    };
    p.run()
}

#[derive(Default, Clone)]
struct ClassDefaults {
    parent: Option<String>,
    /// element kind → attribute → value
    attrs: HashMap<String, HashMap<String, String>>,
}

struct Parser<'a, 'input> {
    doc: &'a Document<'input>,
    file: &'a str,
    classes: HashMap<String, ClassDefaults>,
    degrees: bool,
    eulerseq: [u8; 3],
    warnings: Vec<String>,
}

/// Inertial contributions accumulated into one model body (in the model body's frame).
#[derive(Default)]
struct MassAcc {
    parts: Vec<(f32, [f32; 3], Mat3x3)>,
}

impl MassAcc {
    fn total(&self) -> (f32, [f32; 3], Mat3x3) {
        let m: f32 = self.parts.iter().map(|p| p.0).sum();
        if m <= 0.0 {
            return (0.0, [0.0; 3], [[0.0; 3]; 3]);
        }
        let mut c = [0.0f32; 3];
        for (mi, ci, _) in &self.parts {
            for k in 0..3 {
                c[k] += mi * ci[k] / m;
            }
        }
        let mut inertia = [[0.0; 3]; 3];
        for (mi, ci, ii) in &self.parts {
            let d = [ci[0] - c[0], ci[1] - c[1], ci[2] - c[2]];
            inertia = mat_add(&inertia, &mat_add(ii, &parallel_axis(*mi, d)));
        }
        (m, c, inertia)
    }
}

struct Building {
    bodies: Vec<BodyModel>,
    masses: Vec<MassAcc>,
    /// hinge joints in tree order, with (body index, actuated later)
    joints: Vec<JointModel>,
    sites: Vec<SiteModel>,
    /// tree-order list of qpos widths for keyframes: 1 per hinge, 4 per ball
    qpos_layout: Vec<QposEntry>,
}

enum QposEntry {
    Hinge(usize),
    Ball,
}

impl<'a, 'input> Parser<'a, 'input> {
    fn line(&self, n: Node) -> u32 {
        self.doc.text_pos_at(n.range().start).row
    }

    fn err(&self, n: Node, message: impl Into<String>) -> MjcfError {
        let element = match n.attribute("name") {
            Some(name) => format!("{} name=\"{}\"", n.tag_name().name(), name),
            None => n.tag_name().name().to_string(),
        };
        MjcfError::Element {
            file: self.file.to_string(),
            element,
            line: self.line(n),
            message: message.into(),
        }
    }

    fn warn(&mut self, n: Node, message: impl Into<String>) {
        let msg = format!(
            "{}:{}: <{}>: {}",
            self.file,
            self.line(n),
            n.tag_name().name(),
            message.into()
        );
        tracing::warn!("{msg}");
        self.warnings.push(msg);
    }

    fn run(&mut self) -> Result<RobotModel, MjcfError> {
        let root = self.doc.root_element();
        if root.tag_name().name() != "mujoco" {
            return Err(self.err(root, "root element must be <mujoco>"));
        }
        let name = root.attribute("model").unwrap_or("robot").to_string();
        for c in root.children().filter(|c| c.is_element()) {
            match c.tag_name().name() {
                "compiler" => {
                    if let Some(a) = c.attribute("angle") {
                        self.degrees = match a {
                            "degree" => true,
                            "radian" => false,
                            other => {
                                return Err(self.err(
                                    c,
                                    format!("angle=\"{other}\": expected \"degree\" or \"radian\""),
                                ));
                            }
                        };
                    }
                    if let Some(s) = c.attribute("eulerseq") {
                        let b = s.as_bytes();
                        if b.len() != 3 || !b.iter().all(|x| b"xyzXYZ".contains(x)) {
                            return Err(self.err(
                                c,
                                format!("eulerseq=\"{s}\": expected three of x/y/z/X/Y/Z"),
                            ));
                        }
                        self.eulerseq = [b[0], b[1], b[2]];
                    }
                }
                "default" => self.parse_default(c, None)?,
                _ => {}
            }
        }

        let worldbody = root
            .children()
            .find(|c| c.has_tag_name("worldbody"))
            .ok_or_else(|| self.err(root, "missing <worldbody>"))?;
        let top: Vec<Node> = worldbody
            .children()
            .filter(|c| c.has_tag_name("body"))
            .collect();
        let robot = match top.as_slice() {
            [one] => *one,
            [] => {
                return Err(self.err(worldbody, "no <body>: expected exactly one robot root body"));
            }
            [_, second, ..] => {
                return Err(self.err(
                    *second,
                    "more than one top-level <body>: expected exactly one robot root body",
                ));
            }
        };

        let mut b = Building {
            bodies: Vec::new(),
            masses: Vec::new(),
            joints: Vec::new(),
            sites: Vec::new(),
            qpos_layout: Vec::new(),
        };
        self.visit_body(robot, None, Pose3::IDENTITY, "main", &mut b)?;

        // Finalise inertials.
        for (body, acc) in b.bodies.iter_mut().zip(&b.masses) {
            let (m, c, i) = acc.total();
            body.mass_kg = m;
            body.com_body_m = c;
            body.inertia_com_body_kgm2 = i;
        }
        // Mesh stand-ins need the final inertials.
        for body in &mut b.bodies {
            let (m, c, i) = (body.mass_kg, body.com_body_m, body.inertia_com_body_kgm2);
            for s in body.shapes.iter_mut().filter(|s| s.replaces_mesh.is_some()) {
                s.kind = equivalent_box(m, &i);
                s.body_from_shape = Pose3 {
                    translation_m: c,
                    rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                };
            }
        }

        self.parse_keyframe(root, &mut b)?;
        let joints = self.parse_actuators(root, &mut b)?;
        let sites = b.sites;
        let find_sites = |key: &str| -> Vec<usize> {
            let exact: Vec<usize> = ["right", "left"]
                .iter()
                .filter_map(|side| sites.iter().position(|s| s.name == format!("{side}_{key}")))
                .collect();
            if !exact.is_empty() {
                return exact;
            }
            sites
                .iter()
                .enumerate()
                .filter(|(_, s)| s.name.to_lowercase().contains(key))
                .map(|(i, _)| i)
                .collect()
        };
        let foot_sites = find_sites("foot");
        let hand_sites = find_sites("hand");
        let imu_site = sites.iter().position(|s| s.name == "imu").or_else(|| {
            sites
                .iter()
                .position(|s| s.name.to_lowercase().contains("imu"))
        });
        Ok(RobotModel {
            name,
            bodies: b.bodies,
            joints,
            sites,
            foot_sites,
            hand_sites,
            imu_site,
            warnings: std::mem::take(&mut self.warnings),
        })
    }

    fn parse_default(&mut self, n: Node, parent: Option<&str>) -> Result<(), MjcfError> {
        let class = match (n.attribute("class"), parent) {
            (Some(c), _) => c.to_string(),
            (None, None) => "main".to_string(),
            (None, Some(_)) => return Err(self.err(n, "nested <default> needs a class attribute")),
        };
        let mut cd = ClassDefaults {
            parent: parent.map(str::to_string),
            attrs: HashMap::new(),
        };
        for c in n.children().filter(|c| c.is_element()) {
            if c.has_tag_name("default") {
                continue;
            }
            let map = cd.attrs.entry(c.tag_name().name().to_string()).or_default();
            for a in c.attributes() {
                map.insert(a.name().to_string(), a.value().to_string());
            }
        }
        self.classes.insert(class.clone(), cd);
        for c in n.children().filter(|c| c.has_tag_name("default")) {
            self.parse_default(c, Some(&class))?;
        }
        Ok(())
    }

    /// Attribute of `n` (an element of kind `kind`) with class defaults applied.
    fn attr(&self, n: Node, kind: &str, name: &str, class_ctx: &str) -> Option<String> {
        if let Some(v) = n.attribute(name) {
            return Some(v.to_string());
        }
        let mut class = n.attribute("class").unwrap_or(class_ctx).to_string();
        for _ in 0..64 {
            let cd = self.classes.get(&class)?;
            if let Some(v) = cd.attrs.get(kind).and_then(|m| m.get(name)) {
                return Some(v.clone());
            }
            match &cd.parent {
                Some(p) => class = p.clone(),
                None => {
                    if class == "main" {
                        return None;
                    }
                    class = "main".to_string();
                }
            }
        }
        None
    }

    fn floats(&self, n: Node, attr: &str, text: &str) -> Result<Vec<f32>, MjcfError> {
        text.split_whitespace()
            .map(|t| {
                t.parse::<f32>().map_err(|_| {
                    self.err(
                        n,
                        format!("{attr}=\"{text}\": expected numbers, `{t}` is not one"),
                    )
                })
            })
            .collect()
    }

    fn floats_n<const N: usize>(
        &self,
        n: Node,
        kind: &str,
        attr: &str,
        ctx: &str,
    ) -> Result<Option<[f32; N]>, MjcfError> {
        let Some(text) = self.attr(n, kind, attr, ctx) else {
            return Ok(None);
        };
        let v = self.floats(n, attr, &text)?;
        let arr: [f32; N] = v.as_slice().try_into().map_err(|_| {
            self.err(
                n,
                format!("{attr}=\"{text}\": expected {N} numbers, got {}", v.len()),
            )
        })?;
        Ok(Some(arr))
    }

    fn angle(&self, v: f32) -> f32 {
        if self.degrees { v.to_radians() } else { v }
    }

    /// Orientation from quat / axisangle / euler / zaxis / xyaxes (MJCF precedence: one only).
    fn orientation(&self, n: Node, kind: &str, ctx: &str) -> Result<[f32; 4], MjcfError> {
        use rapier3d::math::{Rotation, Vector};
        if let Some(q) = self.floats_n::<4>(n, kind, "quat", ctx)? {
            // MJCF: w x y z
            return Ok(to_quat([q[1], q[2], q[3], q[0]]).to_array());
        }
        if let Some(a) = self.floats_n::<4>(n, kind, "axisangle", ctx)? {
            let axis = Vector::new(a[0], a[1], a[2]);
            if axis.length() == 0.0 {
                return Err(self.err(n, "axisangle: axis must be non-zero"));
            }
            return Ok(Rotation::from_axis_angle(axis.normalize(), self.angle(a[3])).to_array());
        }
        if let Some(e) = self.floats_n::<3>(n, kind, "euler", ctx)? {
            let mut r = Rotation::IDENTITY;
            for (k, ax) in self.eulerseq.iter().enumerate() {
                let axis = match ax.to_ascii_lowercase() {
                    b'x' => Vector::X,
                    b'y' => Vector::Y,
                    _ => Vector::Z,
                };
                let rk = Rotation::from_axis_angle(axis, self.angle(e[k]));
                // lower case = intrinsic (post-multiply), upper case = extrinsic (pre-multiply)
                r = if ax.is_ascii_lowercase() {
                    r * rk
                } else {
                    rk * r
                };
            }
            return Ok(r.to_array());
        }
        if let Some(z) = self.floats_n::<3>(n, kind, "zaxis", ctx)? {
            let z = Vector::new(z[0], z[1], z[2]);
            if z.length() == 0.0 {
                return Err(self.err(n, "zaxis must be non-zero"));
            }
            return Ok(Rotation::from_rotation_arc(Vector::Z, z.normalize()).to_array());
        }
        if let Some(xy) = self.floats_n::<6>(n, kind, "xyaxes", ctx)? {
            let x = Vector::new(xy[0], xy[1], xy[2]).normalize_or_zero();
            let y0 = Vector::new(xy[3], xy[4], xy[5]);
            let y = (y0 - x * x.dot(y0)).normalize_or_zero();
            let z = x.cross(y);
            if z.length() < 0.5 {
                return Err(self.err(n, "xyaxes must be two non-parallel vectors"));
            }
            let m = rapier3d::math::Matrix::from_cols(x, y, z);
            return Ok(Rotation::from_mat3(&m).to_array());
        }
        Ok([0.0, 0.0, 0.0, 1.0])
    }

    fn frame(&self, n: Node, kind: &str, ctx: &str) -> Result<Pose3, MjcfError> {
        let pos = self.floats_n::<3>(n, kind, "pos", ctx)?.unwrap_or([0.0; 3]);
        Ok(Pose3 {
            translation_m: pos,
            rotation_xyzw: self.orientation(n, kind, ctx)?,
        })
    }

    fn visit_body(
        &mut self,
        n: Node,
        model_parent: Option<usize>,
        model_from_raw_parent: Pose3,
        class_ctx: &str,
        b: &mut Building,
    ) -> Result<(), MjcfError> {
        let ctx = n.attribute("childclass").unwrap_or(class_ctx).to_string();
        let body_name = n.attribute("name").unwrap_or("").to_string();
        let raw_parent_from_raw = self.frame(n, "body", &ctx)?;
        let joints: Vec<Node> = n
            .children()
            .filter(|c| c.has_tag_name("joint") || c.has_tag_name("freejoint"))
            .collect();
        if joints.len() > 1 {
            return Err(self.err(
                n,
                format!(
                    "{} joints in one body: expected at most one (split the body)",
                    joints.len()
                ),
            ));
        }
        let is_root = model_parent.is_none();

        // Either this raw body starts a new model body, or it is welded into the current one.
        let (model_idx, model_from_raw) = if is_root || !joints.is_empty() {
            let parent_from_body = model_from_raw_parent.compose(&raw_parent_from_raw);
            let joint = match joints.first() {
                None => BodyJoint::Fixed,
                Some(j) => self.parse_joint(*j, &ctx, b.bodies.len(), is_root, b)?,
            };
            b.bodies.push(BodyModel {
                name: body_name.clone(),
                parent: model_parent,
                parent_from_body,
                joint,
                mass_kg: 0.0,
                com_body_m: [0.0; 3],
                inertia_com_body_kgm2: [[0.0; 3]; 3],
                shapes: Vec::new(),
                welded_bodies: Vec::new(),
            });
            b.masses.push(MassAcc::default());
            (b.bodies.len() - 1, Pose3::IDENTITY)
        } else {
            let Some(parent) = model_parent else {
                return Err(self.err(n, "internal: welded body without parent"));
            };
            if let Some(body) = b.bodies.get_mut(parent) {
                body.welded_bodies.push(body_name.clone());
            }
            (parent, model_from_raw_parent.compose(&raw_parent_from_raw))
        };

        // Inertial.
        let inertial = n.children().find(|c| c.has_tag_name("inertial"));
        let mut own_inertia: Option<(f32, [f32; 3], Mat3x3)> = None;
        if let Some(inn) = inertial {
            let mass = self
                .floats_n::<1>(inn, "inertial", "mass", &ctx)?
                .ok_or_else(|| self.err(inn, "missing mass"))?[0];
            if mass.is_nan() || mass < 0.0 {
                return Err(self.err(
                    inn,
                    format!("mass=\"{mass}\": expected a non-negative number"),
                ));
            }
            let frame = self.frame(inn, "inertial", &ctx)?;
            let local = if let Some(d) = self.floats_n::<3>(inn, "inertial", "diaginertia", &ctx)? {
                [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]
            } else if let Some(f) = self.floats_n::<6>(inn, "inertial", "fullinertia", &ctx)? {
                // ixx iyy izz ixy ixz iyz
                [[f[0], f[3], f[4]], [f[3], f[1], f[5]], [f[4], f[5], f[2]]]
            } else {
                return Err(self.err(inn, "missing diaginertia or fullinertia"));
            };
            let i_raw = rotate_inertia(to_quat(frame.rotation_xyzw), &local);
            let c_raw = frame.translation_m;
            let c_model = model_from_raw.transform_point(c_raw);
            let i_model = rotate_inertia(to_quat(model_from_raw.rotation_xyzw), &i_raw);
            own_inertia = Some((mass, c_model, i_model));
        }

        // Geoms.
        let mut geom_masses = Vec::new();
        for g in n.children().filter(|c| c.has_tag_name("geom")) {
            if let Some((shape, mass)) = self.parse_geom(g, &ctx, &model_from_raw)? {
                if inertial.is_none() {
                    if let Some(m) = mass {
                        geom_masses.push(m);
                    }
                }
                if let Some(body) = b.bodies.get_mut(model_idx) {
                    body.shapes.push(shape);
                }
            }
        }
        if let Some(acc) = b.masses.get_mut(model_idx) {
            match own_inertia {
                Some(p) => acc.parts.push(p),
                None => acc.parts.extend(geom_masses),
            }
        }

        // Sites.
        for s in n.children().filter(|c| c.has_tag_name("site")) {
            let name = s.attribute("name").unwrap_or("").to_string();
            let f = self.frame(s, "site", &ctx)?;
            b.sites.push(SiteModel {
                name,
                body: model_idx,
                body_from_site: model_from_raw.compose(&f),
            });
        }

        for c in n.children().filter(|c| c.has_tag_name("body")) {
            self.visit_body(c, Some(model_idx), model_from_raw, &ctx, b)?;
        }
        Ok(())
    }

    fn parse_joint(
        &mut self,
        j: Node,
        ctx: &str,
        body: usize,
        is_root: bool,
        b: &mut Building,
    ) -> Result<BodyJoint, MjcfError> {
        let ty = if j.has_tag_name("freejoint") {
            "free".to_string()
        } else {
            self.attr(j, "joint", "type", ctx)
                .unwrap_or_else(|| "hinge".to_string())
        };
        let name = j.attribute("name").unwrap_or("").to_string();
        let num = |p: &Self, a: &str| -> Result<f32, MjcfError> {
            Ok(p.floats_n::<1>(j, "joint", a, ctx)?
                .map(|v| v[0])
                .unwrap_or(0.0))
        };
        match ty.as_str() {
            "free" => {
                if !is_root {
                    return Err(self.err(
                        j,
                        "free joint below the root body: only the root may be free",
                    ));
                }
                Ok(BodyJoint::Free)
            }
            "hinge" => {
                if is_root {
                    return Err(self.err(j, "hinge on the root body: expected a free joint (floating base) or none (fixed base)"));
                }
                let axis = self
                    .floats_n::<3>(j, "joint", "axis", ctx)?
                    .unwrap_or([0.0, 0.0, 1.0]);
                let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
                if len.is_nan() || len <= 0.0 {
                    return Err(self.err(j, "axis must be a non-zero vector"));
                }
                let axis = [axis[0] / len, axis[1] / len, axis[2] / len];
                let anchor = self
                    .floats_n::<3>(j, "joint", "pos", ctx)?
                    .unwrap_or([0.0; 3]);
                let limited = self
                    .attr(j, "joint", "limited", ctx)
                    .unwrap_or_else(|| "auto".to_string());
                let range = self.floats_n::<2>(j, "joint", "range", ctx)?;
                let range_rad = match (limited.as_str(), range) {
                    ("false", _) => None,
                    (_, Some(r)) => {
                        let r = [self.angle(r[0]), self.angle(r[1])];
                        if r[0] > r[1] {
                            return Err(self.err(
                                j,
                                format!("range {} {}: lower bound above upper bound", r[0], r[1]),
                            ));
                        }
                        Some(r)
                    }
                    ("true", None) => return Err(self.err(j, "limited=\"true\" without a range")),
                    _ => None,
                };
                let joint = JointModel {
                    name,
                    body,
                    axis_body: axis,
                    anchor_body_m: anchor,
                    range_rad,
                    default_pos_rad: 0.0,
                    armature_kgm2: num(self, "armature")?,
                    damping_nms_per_rad: num(self, "damping")?,
                    frictionloss_nm: num(self, "frictionloss")?,
                    pd: PdGains {
                        kp_nm_per_rad: 0.0,
                        kd_nms_per_rad: 0.0,
                        effort_limit_nm: 0.0,
                    },
                    actuated: false,
                };
                b.joints.push(joint);
                b.qpos_layout.push(QposEntry::Hinge(b.joints.len() - 1));
                Ok(BodyJoint::Hinge {
                    joint: b.joints.len() - 1,
                })
            }
            "ball" => {
                if is_root {
                    return Err(self.err(
                        j,
                        "ball joint on the root body: expected a free joint or none",
                    ));
                }
                b.qpos_layout.push(QposEntry::Ball);
                Ok(BodyJoint::Ball {
                    name,
                    anchor_body_m: self
                        .floats_n::<3>(j, "joint", "pos", ctx)?
                        .unwrap_or([0.0; 3]),
                    armature_kgm2: num(self, "armature")?,
                    damping_nms_per_rad: num(self, "damping")?,
                })
            }
            other => Err(self.err(
                j,
                format!("joint type \"{other}\" is not supported: expected hinge, ball or free"),
            )),
        }
    }

    /// Returns the shape and, for inertia-from-geom, its mass contribution.
    #[allow(clippy::type_complexity)]
    fn parse_geom(
        &mut self,
        g: Node,
        ctx: &str,
        model_from_raw: &Pose3,
    ) -> Result<Option<(ShapeModel, Option<(f32, [f32; 3], Mat3x3)>)>, MjcfError> {
        use rapier3d::math::{Rotation, Vector};
        let ty = self
            .attr(g, "geom", "type", ctx)
            .unwrap_or_else(|| "sphere".to_string());
        let name = g.attribute("name").unwrap_or("").to_string();
        let size = match self.attr(g, "geom", "size", ctx) {
            Some(t) => self.floats(g, "size", &t)?,
            None => Vec::new(),
        };
        let fromto = self.floats_n::<6>(g, "geom", "fromto", ctx)?;
        let mut frame = self.frame(g, "geom", ctx)?;
        let need = |p: &Self, k: usize| -> Result<f32, MjcfError> {
            size.get(k).copied().ok_or_else(|| {
                p.err(
                    g,
                    format!(
                        "type=\"{ty}\" needs size with at least {} numbers, got {}",
                        k + 1,
                        size.len()
                    ),
                )
            })
        };
        let mut replaces_mesh = None;
        let kind = match ty.as_str() {
            "sphere" => ShapeKind::Sphere { radius_m: need(self, 0)? },
            "box" => ShapeKind::Box { half_extents_m: [need(self, 0)?, need(self, 1)?, need(self, 2)?] },
            "capsule" | "cylinder" => {
                let r = need(self, 0)?;
                let half = if let Some(ft) = fromto {
                    let a = Vector::new(ft[0], ft[1], ft[2]);
                    let c = Vector::new(ft[3], ft[4], ft[5]);
                    let d = c - a;
                    let mid = (a + c) * 0.5;
                    let rot = if d.length() > 0.0 { Rotation::from_rotation_arc(Vector::Z, d.normalize()) } else { Rotation::IDENTITY };
                    frame = Pose3 { translation_m: [mid.x, mid.y, mid.z], rotation_xyzw: rot.to_array() };
                    d.length() * 0.5
                } else {
                    need(self, 1)?
                };
                if ty == "capsule" { ShapeKind::Capsule { radius_m: r, half_length_m: half } } else { ShapeKind::Cylinder { radius_m: r, half_length_m: half } }
            }
            "ellipsoid" => {
                let r = [need(self, 0)?, need(self, 1)?, need(self, 2)?];
                self.warn(g, format!("ellipsoid geom '{name}' approximated by a sphere of radius {} m (the largest semi-axis)", r[0].max(r[1]).max(r[2])));
                ShapeKind::Sphere { radius_m: r[0].max(r[1]).max(r[2]) }
            }
            "mesh" => {
                let mesh = self.attr(g, "geom", "mesh", ctx).unwrap_or_default();
                self.warn(
                    g,
                    format!(
                        "geom '{name}' uses mesh '{mesh}', which is not loaded: replaced by a visual-only box with the body's inertia (equivalent-inertia box at the body CoM), collisions off"
                    ),
                );
                replaces_mesh = Some(mesh);
                ShapeKind::Sphere { radius_m: 0.03 } // resized once the body inertia is known
            }
            "plane" | "hfield" => {
                self.warn(g, format!("{ty} geom '{name}' on a robot body is ignored (the ground is built by the simulator)"));
                return Ok(None);
            }
            other => return Err(self.err(g, format!("geom type \"{other}\" is not supported: expected sphere, box, capsule, cylinder, ellipsoid or mesh"))),
        };
        let int_attr = |p: &Self, a: &str, default: i64| -> Result<i64, MjcfError> {
            match p.attr(g, "geom", a, ctx) {
                Some(t) => t
                    .trim()
                    .parse::<i64>()
                    .map_err(|_| p.err(g, format!("{a}=\"{t}\": expected an integer"))),
                None => Ok(default),
            }
        };
        let contype = int_attr(self, "contype", 1)?;
        let conaffinity = int_attr(self, "conaffinity", 1)?;
        let group = int_attr(self, "group", 0)?;
        let rgba = self
            .floats_n::<4>(g, "geom", "rgba", ctx)?
            .unwrap_or([0.5, 0.5, 0.5, 1.0]);
        let friction = match self.attr(g, "geom", "friction", ctx) {
            Some(t) => self
                .floats(g, "friction", &t)?
                .first()
                .copied()
                .unwrap_or(1.0),
            None => 1.0,
        };
        let body_from_shape = model_from_raw.compose(&frame);
        let is_mesh = replaces_mesh.is_some();
        let shape = ShapeModel {
            name,
            kind,
            body_from_shape,
            rgba,
            collides: !is_mesh && (contype != 0 || conaffinity != 0),
            visual: is_mesh || (0..=2).contains(&group),
            friction,
            replaces_mesh,
        };
        // Mass from geometry (used only when the body has no <inertial>).
        let mass = if is_mesh {
            None
        } else {
            let explicit = self.floats_n::<1>(g, "geom", "mass", ctx)?.map(|v| v[0]);
            let density = self
                .floats_n::<1>(g, "geom", "density", ctx)?
                .map(|v| v[0])
                .unwrap_or(1000.0);
            let (vol, unit_i) = primitive_volume_inertia(&kind);
            let m = explicit.unwrap_or(density * vol);
            let i_local = unit_i.map(|row| row.map(|v| v * m));
            let i_body = rotate_inertia(to_quat(body_from_shape.rotation_xyzw), &i_local);
            Some((m, body_from_shape.translation_m, i_body))
        };
        Ok(Some((shape, mass)))
    }

    fn parse_keyframe(&mut self, root: Node, b: &mut Building) -> Result<(), MjcfError> {
        let Some(kf) = root.children().find(|c| c.has_tag_name("keyframe")) else {
            return Ok(());
        };
        let keys: Vec<Node> = kf.children().filter(|c| c.has_tag_name("key")).collect();
        let Some(key) = keys
            .iter()
            .find(|k| k.attribute("name") == Some("home"))
            .or(keys.first())
            .copied()
        else {
            return Ok(());
        };
        let Some(text) = key.attribute("qpos") else {
            return Ok(());
        };
        let q = self.floats(key, "qpos", text)?;
        let root_free = matches!(b.bodies.first().map(|x| &x.joint), Some(BodyJoint::Free));
        let offset = if root_free { 7 } else { 0 };
        let expected = offset
            + b.qpos_layout
                .iter()
                .map(|e| {
                    if matches!(e, QposEntry::Hinge(_)) {
                        1
                    } else {
                        4
                    }
                })
                .sum::<usize>();
        if q.len() != expected {
            return Err(self.err(
                key,
                format!("qpos has {} numbers: expected {expected}", q.len()),
            ));
        }
        if root_free {
            if let (Some(body), Some(&[x, y, z, qw, qx, qy, qz])) =
                (b.bodies.first_mut(), q.get(0..7))
            {
                body.parent_from_body = Pose3 {
                    translation_m: [x, y, z],
                    rotation_xyzw: to_quat([qx, qy, qz, qw]).to_array(),
                };
            }
        }
        let mut i = offset;
        for e in &b.qpos_layout {
            match e {
                QposEntry::Hinge(j) => {
                    if let (Some(joint), Some(v)) = (b.joints.get_mut(*j), q.get(i)) {
                        joint.default_pos_rad = *v;
                    }
                    i += 1;
                }
                QposEntry::Ball => {
                    self.warn(
                        key,
                        "ball-joint entries of the keyframe are ignored (balls start at identity)",
                    );
                    i += 4;
                }
            }
        }
        Ok(())
    }

    /// Reads `<actuator>` and returns the joints in action order (actuated first).
    fn parse_actuators(
        &mut self,
        root: Node,
        b: &mut Building,
    ) -> Result<Vec<JointModel>, MjcfError> {
        let mut order: Vec<usize> = Vec::new();
        for act in root.children().filter(|c| c.has_tag_name("actuator")) {
            for a in act.children().filter(|c| c.is_element()) {
                let kind = a.tag_name().name();
                let ctx = "main";
                let jname = self.attr(a, kind, "joint", ctx).ok_or_else(|| {
                    self.err(
                        a,
                        "missing joint attribute (only joint actuators are supported)",
                    )
                })?;
                let Some(ji) = b.joints.iter().position(|j| j.name == jname) else {
                    return Err(self.err(
                        a,
                        format!("joint=\"{jname}\" names no hinge joint of the model"),
                    ));
                };
                if kind != "position" {
                    self.warn(a, format!("<{kind}> actuator on '{jname}' is not supported (only <position>): joint left passive"));
                    continue;
                }
                if order.contains(&ji) {
                    return Err(self.err(a, format!("joint '{jname}' has two actuators")));
                }
                let kp = self
                    .floats_n::<1>(a, kind, "kp", ctx)?
                    .map(|v| v[0])
                    .unwrap_or(1.0);
                let kv = self
                    .floats_n::<1>(a, kind, "kv", ctx)?
                    .map(|v| v[0])
                    .unwrap_or(0.0);
                let limited = self
                    .attr(a, kind, "forcelimited", ctx)
                    .unwrap_or_else(|| "auto".to_string());
                let fr = self.floats_n::<2>(a, kind, "forcerange", ctx)?;
                let effort = match (limited.as_str(), fr) {
                    ("false", _) | (_, None) => UNLIMITED_EFFORT_NM,
                    (_, Some(r)) => r[0].abs().min(r[1].abs()),
                };
                if let Some(j) = b.joints.get_mut(ji) {
                    j.pd = PdGains {
                        kp_nm_per_rad: kp,
                        kd_nms_per_rad: kv,
                        effort_limit_nm: effort,
                    };
                    j.actuated = true;
                }
                order.push(ji);
            }
        }
        let n = b.joints.len();
        let mut perm = order.clone();
        perm.extend((0..n).filter(|i| !order.contains(i)));
        let mut new_index = vec![0usize; n];
        for (new, old) in perm.iter().enumerate() {
            if let Some(slot) = new_index.get_mut(*old) {
                *slot = new;
            }
        }
        for body in &mut b.bodies {
            if let BodyJoint::Hinge { joint } = &mut body.joint {
                *joint = new_index.get(*joint).copied().unwrap_or(*joint);
            }
        }
        Ok(perm
            .iter()
            .filter_map(|i| b.joints.get(*i).cloned())
            .collect())
    }
}

/// Volume (m³) and inertia per unit mass (about the shape centre, shape axes) of a primitive.
fn primitive_volume_inertia(kind: &ShapeKind) -> (f32, Mat3x3) {
    use std::f32::consts::PI;
    let diag = |a: f32, b: f32, c: f32| [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]];
    match *kind {
        ShapeKind::Sphere { radius_m: r } => (
            4.0 / 3.0 * PI * r * r * r,
            diag(0.4 * r * r, 0.4 * r * r, 0.4 * r * r),
        ),
        ShapeKind::Box { half_extents_m: h } => {
            let (x, y, z) = (h[0] * h[0], h[1] * h[1], h[2] * h[2]);
            (
                8.0 * h[0] * h[1] * h[2],
                diag((y + z) / 3.0, (x + z) / 3.0, (x + y) / 3.0),
            )
        }
        ShapeKind::Cylinder {
            radius_m: r,
            half_length_m: h,
        } => {
            let l = 2.0 * h;
            let t = (3.0 * r * r + l * l) / 12.0;
            (PI * r * r * l, diag(t, t, 0.5 * r * r))
        }
        ShapeKind::Capsule {
            radius_m: r,
            half_length_m: h,
        } => {
            let l = 2.0 * h;
            let vc = PI * r * r * l;
            let vs = 4.0 / 3.0 * PI * r * r * r;
            let v = vc + vs;
            let (fc, fs) = (vc / v, vs / v);
            let t = fc * (3.0 * r * r + l * l) / 12.0
                + fs * (0.4 * r * r + l * l / 4.0 + 3.0 * l * r / 8.0);
            (v, diag(t, t, fc * 0.5 * r * r + fs * 0.4 * r * r))
        }
    }
}

/// The box whose inertia about its centre matches `inertia` (diagonal terms) for mass `m`.
fn equivalent_box(m: f32, inertia: &Mat3x3) -> ShapeKind {
    let [ixx, iyy, izz] = [inertia[0][0], inertia[1][1], inertia[2][2]];
    let half = |a: f32, b: f32, c: f32| -> f32 {
        if m > 0.0 {
            (1.5 * (b + c - a).max(0.0) / m).sqrt().max(0.01)
        } else {
            0.03
        }
    };
    ShapeKind::Box {
        half_extents_m: [
            half(ixx, iyy, izz),
            half(iyy, ixx, izz),
            half(izz, ixx, iyy),
        ],
    }
}
