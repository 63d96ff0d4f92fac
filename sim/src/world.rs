//! One rapier world holding one robot: building (with randomisation), PD stepping, pushes and
//! sensor extraction. Worlds share nothing, so a batch can step them on any thread.

use rapier3d::dynamics::{
    CCDSolver, CoefficientCombineRule, GenericJointBuilder, ImpulseJointHandle, ImpulseJointSet,
    IntegrationParameters, IslandManager, JointAxesMask, JointAxis, MotorModel, MultibodyIndex,
    MultibodyJointSet, RigidBodyBuilder, RigidBodyHandle, RigidBodySet, SoftBodySet,
};
use rapier3d::geometry::{
    BroadPhaseBvh, ColliderBuilder, ColliderHandle, ColliderSet, Group, InteractionGroups,
    InteractionTestMode, NarrowPhase,
};
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::pipeline::PhysicsPipeline;

use crate::config::{GroundConfig, JointRepresentation, RandomPush, SimConfig};
use crate::error::SimError;
use crate::math::{Pose3, from_pose, mat_from, rotate_inertia, to_arr, to_pose};
use crate::model::{BodyJoint, PdGains, RobotModel, ShapeKind};
use crate::rng::Rng;
use crate::sensors::{FootSensor, Sensors};

/// A push on the base.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Push {
    /// A constant world-frame force at the base CoM for a duration.
    Force {
        /// Force, world frame, N.
        force_world_n: [f32; 3],
        /// Duration, s (rounded to whole physics steps, at least one).
        duration_secs: f32,
    },
    /// An instantaneous change of the base velocity (the whole robot moves with it).
    Velocity {
        /// Δv, world frame, m/s.
        delta_linvel_world_mps: [f32; 3],
        /// Δω, world frame, rad/s.
        delta_angvel_world_radps: [f32; 3],
    },
}

impl Push {
    /// The same push with its force or velocity change multiplied by `scale`.
    pub fn scaled(self, scale: f32) -> Self {
        match self {
            Self::Force {
                force_world_n,
                duration_secs,
            } => Self::Force {
                force_world_n: force_world_n.map(|f| f * scale),
                duration_secs,
            },
            Self::Velocity {
                delta_linvel_world_mps,
                delta_angvel_world_radps,
            } => Self::Velocity {
                delta_linvel_world_mps: delta_linvel_world_mps.map(|v| v * scale),
                delta_angvel_world_radps: delta_angvel_world_radps.map(|w| w * scale),
            },
        }
    }
}

/// Physical parameters of one env after randomisation.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct EnvParams {
    pub mass_scale: Vec<f32>,
    pub base_com_offset_m: [f32; 3],
    pub friction: Option<f32>,
    pub gains: Vec<PdGains>,
    pub base_pose: Pose3,
    pub joint_pos_rad: Vec<f32>,
}

impl EnvParams {
    pub(crate) fn sample(model: &RobotModel, cfg: &SimConfig, rng: &mut Rng) -> Self {
        let r = &cfg.randomization;
        let nb = model.bodies.len();
        let mut p = EnvParams {
            mass_scale: vec![1.0; nb],
            base_com_offset_m: [0.0; 3],
            friction: cfg.friction,
            gains: model.joints.iter().map(|j| j.pd).collect(),
            base_pose: model.root_pose_world(),
            joint_pos_rad: model.default_joint_pos_rad(),
        };
        if r.enabled {
            p.friction = Some(rng.range(r.friction));
            for s in &mut p.mass_scale {
                *s = rng.range(r.link_mass_scale);
            }
            for k in 0..3 {
                p.base_com_offset_m[k] = rng.sym(r.base_com_offset_m[k]);
            }
            for g in &mut p.gains {
                g.kp_nm_per_rad *= rng.range(r.kp_scale);
                g.kd_nms_per_rad *= rng.range(r.kd_scale);
            }
        }
        let rc = &cfg.reset;
        let dx = rng.sym(rc.base_xy_m);
        let dy = rng.sym(rc.base_xy_m);
        let dz = rng.range(rc.base_z_m);
        let yaw = rng.sym(rc.yaw_rad);
        let t = &mut p.base_pose.translation_m;
        t[0] += dx;
        t[1] += dy;
        t[2] += dz;
        let q = Rotation::from_axis_angle(Vector::Z, yaw)
            * crate::math::to_quat(p.base_pose.rotation_xyzw);
        p.base_pose.rotation_xyzw = q.to_array();
        for (q, j) in p.joint_pos_rad.iter_mut().zip(&model.joints) {
            *q += rng.sym(rc.joint_pos_rad);
            if let Some([lo, hi]) = j.range_rad {
                *q = q.clamp(lo, hi);
            }
        }
        if rc.snap_to_ground
            && matches!(
                model.bodies.first().map(|b| &b.joint),
                Some(BodyJoint::Free)
            )
        {
            let ground_z = match cfg.ground {
                GroundConfig::HeightField { amplitude_m, .. } => amplitude_m,
                _ => 0.0,
            };
            let poses = forward_kinematics(model, to_pose(&p.base_pose), &p.joint_pos_rad);
            if let Some(low) = lowest_collision_z(model, &poses) {
                p.base_pose.translation_m[2] += ground_z + dz - low;
            }
        }
        p
    }
}

pub(crate) struct EnvWorld {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    soft_bodies: SoftBodySet,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    gravity: Vector,
    ground: Option<ColliderHandle>,
    body_handles: Vec<RigidBodyHandle>,
    mb: Option<MultibodyIndex>,
    /// per joint (action order): (multibody link id, assembly dof index)
    joint_links: Vec<(usize, usize)>,
    /// per joint (action order), with impulse joints: the constraint and its frames
    hinges: Vec<ImpulseHinge>,
    /// inertia about CoM in body axes, per body (after randomisation)
    inertia_body: Vec<crate::math::Mat3x3>,
    pub env: EnvParams,
    pub targets_rad: Vec<f32>,
    pub time_secs: f32,
    pub force_push: Option<([f32; 3], u32)>,
    pub pending_velocity_push: Option<([f32; 3], [f32; 3])>,
    pub scheduled: Vec<(f32, Push)>,
    pub next_random_push_secs: f32,
    pub rng: Rng,
    last_dt: f32,
}

/// A hinge simulated as an impulse joint: what the sensors and the PD update need.
#[derive(Clone, Copy)]
struct ImpulseHinge {
    handle: ImpulseJointHandle,
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    /// joint frame in the parent body's frame (its x axis is the hinge axis)
    parent_from_joint: Pose,
    /// joint frame in the child body's frame
    child_from_joint: Pose,
    /// passive joint damping, added to the motor's damping
    damping_nms_per_rad: f32,
}

fn model_err(model: &RobotModel, message: impl Into<String>) -> SimError {
    SimError::Model {
        model: model.name.clone(),
        message: message.into(),
    }
}

/// Lowest world z of any collision shape with the bodies at `poses`.
pub(crate) fn lowest_collision_z(model: &RobotModel, poses: &[Pose]) -> Option<f32> {
    let mut low: Option<f32> = None;
    for (b, wp) in model.bodies.iter().zip(poses) {
        for sh in b.shapes.iter().filter(|s| s.collides) {
            let w = *wp * to_pose(&sh.body_from_shape);
            let c = w.translation.z;
            let z_axis = w.rotation * Vector::Z;
            let z = match sh.kind {
                ShapeKind::Sphere { radius_m } => c - radius_m,
                ShapeKind::Capsule {
                    radius_m,
                    half_length_m,
                } => c - half_length_m * z_axis.z.abs() - radius_m,
                ShapeKind::Cylinder {
                    radius_m,
                    half_length_m,
                } => {
                    c - half_length_m * z_axis.z.abs()
                        - radius_m * (1.0 - z_axis.z * z_axis.z).max(0.0).sqrt()
                }
                ShapeKind::Box { half_extents_m: h } => {
                    let ax = w.rotation * Vector::X;
                    let ay = w.rotation * Vector::Y;
                    c - h[0] * ax.z.abs() - h[1] * ay.z.abs() - h[2] * z_axis.z.abs()
                }
            };
            low = Some(low.map_or(z, |l: f32| l.min(z)));
        }
    }
    low
}

/// Forward kinematics of the model at joint positions `q` (action order) with the root at
/// `world_from_root`; returns world_from_body per body.
pub(crate) fn forward_kinematics(
    model: &RobotModel,
    world_from_root: Pose,
    q: &[f32],
) -> Vec<Pose> {
    let mut out: Vec<Pose> = Vec::with_capacity(model.bodies.len());
    for (i, b) in model.bodies.iter().enumerate() {
        let parent = b.parent.and_then(|p| out.get(p).copied());
        let pose = match parent {
            None => {
                if i == 0 {
                    world_from_root
                } else {
                    to_pose(&b.parent_from_body)
                }
            }
            Some(wp) => {
                let mut local = to_pose(&b.parent_from_body);
                if let BodyJoint::Hinge { joint } = b.joint {
                    if let Some(j) = model.joints.get(joint) {
                        let a = Vector::from(j.anchor_body_m);
                        let r = Rotation::from_axis_angle(
                            Vector::from(j.axis_body),
                            q.get(joint).copied().unwrap_or(0.0),
                        );
                        local = local
                            * Pose::from_translation(a)
                            * Pose::from_rotation(r)
                            * Pose::from_translation(-a);
                    }
                }
                wp * local
            }
        };
        out.push(pose);
    }
    out
}

impl EnvWorld {
    pub(crate) fn build(
        model: &RobotModel,
        cfg: &SimConfig,
        env: EnvParams,
        rng: Rng,
    ) -> Result<Self, SimError> {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let robot_groups =
            InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
        let ground_groups =
            InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And);

        let world_from_root = to_pose(&env.base_pose);
        let poses = forward_kinematics(model, world_from_root, &env.joint_pos_rad);
        let mut body_handles = Vec::with_capacity(model.bodies.len());
        let mut inertia_body = Vec::with_capacity(model.bodies.len());
        for (i, b) in model.bodies.iter().enumerate() {
            let scale = env.mass_scale.get(i).copied().unwrap_or(1.0);
            let mut com = b.com_body_m;
            if i == 0 {
                for k in 0..3 {
                    com[k] += env.base_com_offset_m[k];
                }
            }
            // Tiny floor on mass/inertia keeps the multibody mass matrix invertible.
            let mass = (b.mass_kg * scale).max(1.0e-4);
            let mut inertia = b.inertia_com_body_kgm2.map(|r| r.map(|v| v * scale));
            for k in 0..3 {
                inertia[k][k] = inertia[k][k].max(1.0e-8);
            }
            inertia_body.push(inertia);
            if cfg.joint_representation == JointRepresentation::Impulse {
                // Impulse joints have no armature: the hinge's armature is added to the child
                // body's inertia about the hinge axis (through its CoM), which gives a single
                // joint the same effective inertia and keeps near-massless links between two
                // hinges (Themis' ankle link: 0.05 kg, 8e-6 kg·m²) from stalling the solver.
                // The momentum sensors keep the physical inertia (as armature is joint-space
                // inertia with multibody joints).
                if let BodyJoint::Hinge { joint } = b.joint {
                    if let Some(j) = model.joints.get(joint) {
                        let a = j.axis_body;
                        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                        if n > 0.0 {
                            for r in 0..3 {
                                for c in 0..3 {
                                    inertia[r][c] += j.armature_kgm2 * a[r] * a[c] / (n * n);
                                }
                            }
                        }
                    }
                }
            }
            let mprops =
                MassProperties::with_inertia_matrix(Vector::from(com), mass, mat_from(&inertia));
            let pose = poses.get(i).copied().unwrap_or(Pose::IDENTITY);
            let builder = if i == 0 && matches!(b.joint, BodyJoint::Fixed) {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::dynamic()
            };
            let rb = builder
                .pose(pose)
                .additional_mass_properties(mprops)
                .can_sleep(false)
                .build();
            let h = bodies.insert(rb);
            body_handles.push(h);
            for s in b.shapes.iter().filter(|s| s.collides) {
                let local = to_pose(&s.body_from_shape);
                let cb = match s.kind {
                    ShapeKind::Box { half_extents_m: e } => {
                        ColliderBuilder::cuboid(e[0], e[1], e[2]).position(local)
                    }
                    ShapeKind::Sphere { radius_m } => {
                        ColliderBuilder::ball(radius_m).position(local)
                    }
                    ShapeKind::Capsule {
                        radius_m,
                        half_length_m,
                    } => ColliderBuilder::capsule_z(half_length_m, radius_m).position(local),
                    ShapeKind::Cylinder {
                        radius_m,
                        half_length_m,
                    } => ColliderBuilder::cylinder(half_length_m, radius_m).position(
                        local
                            * Pose::from_rotation(Rotation::from_axis_angle(
                                Vector::X,
                                std::f32::consts::FRAC_PI_2,
                            )),
                    ),
                };
                let c = cb
                    .density(0.0)
                    .friction(env.friction.unwrap_or(s.friction))
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .restitution(0.0)
                    .collision_groups(robot_groups)
                    .user_data(i as u128)
                    .build();
                colliders.insert_with_parent(c, h, &mut bodies);
            }
            if let Some(rb) = bodies.get_mut(h) {
                rb.recompute_mass_properties_from_colliders(&colliders);
            }
        }

        // Joints.
        let impulse = cfg.joint_representation == JointRepresentation::Impulse;
        let mut impulse_joints = ImpulseJointSet::new();
        let mut joint_body_handles = Vec::new();
        let mut hinge_frames = Vec::new();
        let mut hinge_handles = Vec::new();
        for (i, b) in model.bodies.iter().enumerate().skip(1) {
            let (Some(parent), Some(&child_h)) = (b.parent, body_handles.get(i)) else {
                return Err(model_err(
                    model,
                    format!("body {} ({}) has no parent", i, b.name),
                ));
            };
            let Some(&parent_h) = body_handles.get(parent) else {
                return Err(model_err(
                    model,
                    format!("body {} ({}) has a bad parent index {parent}", i, b.name),
                ));
            };
            let parent_from_body = to_pose(&b.parent_from_body);
            let joint = match &b.joint {
                BodyJoint::Hinge { joint } => {
                    let Some(j) = model.joints.get(*joint) else {
                        return Err(model_err(
                            model,
                            format!("body {} references joint {joint}", b.name),
                        ));
                    };
                    let gains = env.gains.get(*joint).copied().unwrap_or(j.pd);
                    let extra_damping = if impulse { j.damping_nms_per_rad } else { 0.0 };
                    let ra = Rotation::from_rotation_arc(
                        Vector::X,
                        Vector::from(j.axis_body).normalize(),
                    );
                    let frame2 = Pose::from_parts(Vector::from(j.anchor_body_m), ra);
                    let frame1 = parent_from_body * frame2;
                    let mut gb = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                        .local_frame1(frame1)
                        .local_frame2(frame2)
                        .contacts_enabled(false)
                        .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                        .motor_position(
                            JointAxis::AngX,
                            env.joint_pos_rad.get(*joint).copied().unwrap_or(0.0),
                            gains.kp_nm_per_rad,
                            gains.kd_nms_per_rad + extra_damping,
                        )
                        .motor_max_force(JointAxis::AngX, gains.effort_limit_nm);
                    if let Some(r) = j.range_rad {
                        gb = gb.limits(JointAxis::AngX, r);
                    }
                    joint_body_handles.push((*joint, child_h));
                    hinge_frames.push((*joint, parent_h, child_h, frame1, frame2, extra_damping));
                    gb.build()
                }
                BodyJoint::Ball { anchor_body_m, .. } => {
                    let frame2 = Pose::from_translation(Vector::from(*anchor_body_m));
                    GenericJointBuilder::new(JointAxesMask::LOCKED_SPHERICAL_AXES)
                        .local_frame1(parent_from_body * frame2)
                        .local_frame2(frame2)
                        .contacts_enabled(false)
                        .build()
                }
                BodyJoint::Free | BodyJoint::Fixed => {
                    return Err(model_err(
                        model,
                        format!("body {} below the root has a free/fixed joint", b.name),
                    ));
                }
            };
            if impulse {
                let handle = impulse_joints.insert(parent_h, child_h, joint, true);
                if matches!(b.joint, BodyJoint::Hinge { .. }) {
                    hinge_handles.push(handle);
                }
            } else {
                multibody_joints
                    .insert(parent_h, child_h, joint, true)
                    .ok_or_else(|| {
                        model_err(
                            model,
                            format!("rapier refused the joint of body {}", b.name),
                        )
                    })?;
            }
        }
        let mut hinges = Vec::new();
        if impulse {
            let mut by_joint: Vec<Option<ImpulseHinge>> = vec![None; model.joints.len()];
            for (&(ji, parent, child, frame1, frame2, damping), &handle) in
                hinge_frames.iter().zip(&hinge_handles)
            {
                if let Some(slot) = by_joint.get_mut(ji) {
                    *slot = Some(ImpulseHinge {
                        handle,
                        parent,
                        child,
                        parent_from_joint: frame1,
                        child_from_joint: frame2,
                        damping_nms_per_rad: damping,
                    });
                }
            }
            for (ji, h) in by_joint.into_iter().enumerate() {
                let Some(h) = h else {
                    return Err(model_err(
                        model,
                        format!("joint {ji} is not the hinge of any body"),
                    ));
                };
                hinges.push(h);
            }
        }

        let mut joint_links = vec![(0usize, 0usize); model.joints.len()];
        let mut mb_index = None;
        if let Some(&root_h) = body_handles.first() {
            if let Some(link) = multibody_joints.rigid_body_link(root_h).copied() {
                mb_index = Some(link.multibody);
                if let Some(mb) = multibody_joints.get_multibody_mut(link.multibody) {
                    mb.forward_kinematics(&bodies, true);
                    let ndofs = mb.ndofs();
                    let mut disp = vec![0.0f32; ndofs];
                    for &(ji, h) in &joint_body_handles {
                        let Some(lid) = multibody_joints_link_id(&bodies, h, mb) else {
                            continue;
                        };
                        let Some(l) = mb.link(lid) else { continue };
                        let dof = l.assembly_id();
                        if let (Some(slot), Some(q)) =
                            (disp.get_mut(dof), env.joint_pos_rad.get(ji))
                        {
                            *slot = *q;
                        }
                        if let Some(jl) = joint_links.get_mut(ji) {
                            *jl = (lid, dof);
                        }
                    }
                    mb.apply_displacements(&disp);
                    mb.forward_kinematics(&bodies, true);
                    mb.update_rigid_bodies(&mut bodies, true);
                    // Damping and armature: exact model values on every dof (the root's 6 dofs
                    // get none; rapier's default 0.1 angular damping is removed).
                    mb.damping_mut().fill(0.0);
                    mb.armature_mut().fill(0.0);
                    for (ji, j) in model.joints.iter().enumerate() {
                        if let Some(&(_, dof)) = joint_links.get(ji) {
                            if let Some(d) = mb.damping_mut().get_mut(dof) {
                                *d = j.damping_nms_per_rad;
                            }
                            if let Some(a) = mb.armature_mut().get_mut(dof) {
                                *a = j.armature_kgm2;
                            }
                        }
                    }
                    for b in &model.bodies {
                        if let BodyJoint::Ball {
                            armature_kgm2,
                            damping_nms_per_rad,
                            ..
                        } = b.joint
                        {
                            let Some(h) =
                                model.body_index(&b.name).and_then(|i| body_handles.get(i))
                            else {
                                continue;
                            };
                            let Some(lid) = multibody_joints_link_id(&bodies, *h, mb) else {
                                continue;
                            };
                            let Some(dof) = mb.link(lid).map(|l| l.assembly_id()) else {
                                continue;
                            };
                            for k in 0..3 {
                                if let Some(d) = mb.damping_mut().get_mut(dof + k) {
                                    *d = damping_nms_per_rad;
                                }
                                if let Some(a) = mb.armature_mut().get_mut(dof + k) {
                                    *a = armature_kgm2;
                                }
                            }
                        }
                    }
                }
            }
        }
        if model.joints.is_empty() || impulse {
            mb_index = None;
        } else if mb_index.is_none() {
            return Err(model_err(
                model,
                "the joints did not form a multibody rooted at body 0",
            ));
        }

        // Ground.
        let ground = match &cfg.ground {
            GroundConfig::None => None,
            GroundConfig::Flat => {
                let g = bodies.insert(RigidBodyBuilder::fixed().build());
                let c = ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
                    .friction(0.0)
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .collision_groups(ground_groups)
                    .user_data(u128::MAX)
                    .build();
                Some(colliders.insert_with_parent(c, g, &mut bodies))
            }
            GroundConfig::HeightField {
                size_m,
                cells,
                amplitude_m,
                seed,
            } => {
                let (nx, ny) = (cells[0].max(1) + 1, cells[1].max(1) + 1);
                let mut trng = Rng::new(*seed);
                let data: Vec<f32> = (0..nx * ny)
                    .map(|_| trng.uniform(0.0, *amplitude_m))
                    .collect();
                let heights = rapier3d::parry::utils::Array2::new(nx, ny, data);
                let g = bodies.insert(RigidBodyBuilder::fixed().build());
                // parry's height-field is y-up; rotate it so heights point along +z.
                let c =
                    ColliderBuilder::heightfield(heights, Vector::new(size_m[0], 1.0, size_m[1]))
                        .position(Pose::from_rotation(Rotation::from_axis_angle(
                            Vector::X,
                            std::f32::consts::FRAC_PI_2,
                        )))
                        .friction(0.0)
                        .friction_combine_rule(CoefficientCombineRule::Max)
                        .collision_groups(ground_groups)
                        .user_data(u128::MAX)
                        .build();
                Some(colliders.insert_with_parent(c, g, &mut bodies))
            }
        };

        let params = IntegrationParameters {
            dt: cfg.physics_dt_secs,
            num_solver_iterations: cfg.solver_iterations.max(1),
            num_internal_pgs_iterations: cfg.internal_pgs_iterations.max(1),
            num_internal_stabilization_iterations: cfg.stabilization_iterations,
            warmstart_joints: cfg.warmstart_joints,
            ..IntegrationParameters::default()
        };
        let mut rng = rng;
        let next_random_push_secs = if cfg.pushes.enabled {
            rng.range(cfg.pushes.interval_secs)
        } else {
            f32::INFINITY
        };
        let targets_rad = env.joint_pos_rad.clone();
        Ok(Self {
            bodies,
            colliders,
            impulse_joints,
            multibody_joints,
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd: CCDSolver::new(),
            soft_bodies: SoftBodySet::new(),
            pipeline: PhysicsPipeline::new(),
            params,
            gravity: Vector::new(0.0, 0.0, -cfg.gravity_mps2),
            ground,
            body_handles,
            mb: mb_index,
            joint_links,
            hinges,
            inertia_body,
            env,
            targets_rad,
            time_secs: 0.0,
            force_push: None,
            pending_velocity_push: None,
            scheduled: Vec::new(),
            next_random_push_secs,
            rng,
            last_dt: cfg.physics_dt_secs,
        })
    }

    /// Starts a push now (force pushes last whole physics steps).
    pub(crate) fn start_push(&mut self, push: Push) {
        match push {
            Push::Force {
                force_world_n,
                duration_secs,
            } => {
                let steps = (duration_secs / self.params.dt).round().max(1.0) as u32;
                self.force_push = Some((force_world_n, steps));
            }
            Push::Velocity {
                delta_linvel_world_mps,
                delta_angvel_world_radps,
            } => {
                self.pending_velocity_push =
                    Some((delta_linvel_world_mps, delta_angvel_world_radps));
            }
        }
    }

    fn apply_velocity_push(&mut self, dv: [f32; 3], dw: [f32; 3]) {
        if !self.hinges.is_empty() {
            // Maximal coordinates: the whole robot gets the rigid velocity change of its base
            // (what adding Δv, Δω to a multibody's root velocity does).
            let (dv, dw) = (Vector::from(dv), Vector::from(dw));
            let Some(c0) = self
                .body_handles
                .first()
                .and_then(|h| self.bodies.get(*h))
                .map(|rb| rb.center_of_mass())
            else {
                return;
            };
            for h in &self.body_handles {
                if let Some(rb) = self.bodies.get_mut(*h) {
                    let v = rb.linvel() + dv + dw.cross(rb.center_of_mass() - c0);
                    let w = rb.angvel() + dw;
                    rb.set_linvel(v, true);
                    rb.set_angvel(w, true);
                }
            }
            return;
        }
        let Some(mbi) = self.mb else {
            if let Some(rb) = self
                .body_handles
                .first()
                .and_then(|h| self.bodies.get_mut(*h))
            {
                let v = rb.linvel() + Vector::from(dv);
                let w = rb.angvel() + Vector::from(dw);
                rb.set_linvel(v, true);
                rb.set_angvel(w, true);
            }
            return;
        };
        if let Some(mb) = self.multibody_joints.get_multibody_mut(mbi) {
            if mb.root().joint().ndofs() == 6 {
                let mut v = mb.generalized_velocity_mut();
                for k in 0..3 {
                    if let Some(x) = v.get_mut(k) {
                        *x += dv[k];
                    }
                    if let Some(x) = v.get_mut(3 + k) {
                        *x += dw[k];
                    }
                }
            }
        }
    }

    fn handle_events(&mut self, cfg: &SimConfig, control_dt: f32) {
        // Scheduled pushes due within this control step start now.
        let t = self.time_secs;
        let mut due = Vec::new();
        self.scheduled.retain(|(at, p)| {
            if *at <= t + 0.5 * control_dt {
                due.push(*p);
                false
            } else {
                true
            }
        });
        for p in due {
            self.start_push(p);
        }
        if cfg.pushes.enabled && t + 0.5 * control_dt >= self.next_random_push_secs {
            let push = match cfg.pushes.mode {
                RandomPush::Velocity {
                    max_linvel_mps: l,
                    max_angvel_radps: a,
                } => {
                    let r = &mut self.rng;
                    Push::Velocity {
                        delta_linvel_world_mps: [r.sym(l[0]), r.sym(l[1]), r.sym(l[2])],
                        delta_angvel_world_radps: [r.sym(a[0]), r.sym(a[1]), r.sym(a[2])],
                    }
                }
                RandomPush::Force {
                    magnitude_n,
                    duration_secs,
                } => {
                    let m = self.rng.range(magnitude_n);
                    let th = self.rng.uniform(0.0, std::f32::consts::TAU);
                    Push::Force {
                        force_world_n: [m * th.cos(), m * th.sin(), 0.0],
                        duration_secs,
                    }
                }
            };
            self.start_push(push.scaled(cfg.pushes.scale));
            self.next_random_push_secs = t + self.rng.range(cfg.pushes.interval_secs);
        }
    }

    /// One control step: set PD targets, run `decimation` physics steps.
    pub(crate) fn step(&mut self, cfg: &SimConfig, targets_rad: &[f32]) {
        let control_dt = self.params.dt * cfg.decimation as f32;
        self.handle_events(cfg, control_dt);
        if let Some((dv, dw)) = self.pending_velocity_push.take() {
            self.apply_velocity_push(dv, dw);
        }
        for (t, x) in self.targets_rad.iter_mut().zip(targets_rad) {
            *t = *x;
        }
        if let Some(mbi) = self.mb {
            if let Some(mb) = self.multibody_joints.get_multibody_mut(mbi) {
                for (ji, &(lid, _)) in self.joint_links.iter().enumerate() {
                    let (Some(target), Some(g)) =
                        (self.targets_rad.get(ji), self.env.gains.get(ji))
                    else {
                        continue;
                    };
                    if let Some(link) = mb.link_mut(lid) {
                        link.joint.data.set_motor_position(
                            JointAxis::AngX,
                            *target,
                            g.kp_nm_per_rad,
                            g.kd_nms_per_rad,
                        );
                    }
                }
            }
        }
        for (ji, h) in self.hinges.iter().enumerate() {
            let (Some(target), Some(g)) = (self.targets_rad.get(ji), self.env.gains.get(ji)) else {
                continue;
            };
            if let Some(joint) = self.impulse_joints.get_mut(h.handle, true) {
                joint.data.set_motor_position(
                    JointAxis::AngX,
                    *target,
                    g.kp_nm_per_rad,
                    g.kd_nms_per_rad + h.damping_nms_per_rad,
                );
            }
        }
        for _ in 0..cfg.decimation.max(1) {
            let base = self.body_handles.first().copied();
            if let (Some((f, steps)), Some(h)) = (self.force_push, base) {
                if let Some(rb) = self.bodies.get_mut(h) {
                    rb.reset_forces(true);
                    rb.add_force(Vector::from(f), true);
                }
                self.force_push = if steps > 1 {
                    Some((f, steps - 1))
                } else {
                    None
                };
            } else if let Some(rb) = base.and_then(|h| self.bodies.get_mut(h)) {
                if rb.user_force() != Vector::ZERO {
                    rb.reset_forces(true);
                }
            }
            self.pipeline.step(
                self.gravity,
                &self.params,
                &mut self.islands,
                &mut self.broad_phase,
                &mut self.narrow_phase,
                &mut self.bodies,
                &mut self.colliders,
                &mut self.impulse_joints,
                &mut self.multibody_joints,
                &mut self.soft_bodies,
                &mut self.ccd,
                &(),
                &(),
            );
            self.last_dt = self.params.dt;
            self.time_secs += self.params.dt;
        }
        if let Some(rb) = self
            .body_handles
            .first()
            .and_then(|h| self.bodies.get_mut(*h))
        {
            if self.force_push.is_none() && rb.user_force() != Vector::ZERO {
                rb.reset_forces(true);
            }
        }
    }

    /// World poses of all bodies (model order).
    pub(crate) fn body_poses(&self, out: &mut Vec<Pose3>) {
        out.clear();
        for h in &self.body_handles {
            out.push(
                self.bodies
                    .get(*h)
                    .map(|rb| from_pose(rb.position()))
                    .unwrap_or_default(),
            );
        }
    }

    /// Joint `ji`'s angle, rate and PD torque (clipped to the effort limit) into `s`.
    fn write_joint(&self, s: &mut Sensors, ji: usize, q: f32, qd: f32) {
        if let Some(x) = s.joint_pos_rad.get_mut(ji) {
            *x = q;
        }
        if let Some(x) = s.joint_vel_radps.get_mut(ji) {
            *x = qd;
        }
        if let (Some(x), Some(g), Some(t)) = (
            s.joint_torque_nm.get_mut(ji),
            self.env.gains.get(ji),
            self.targets_rad.get(ji),
        ) {
            *x = (g.kp_nm_per_rad * (t - q) - g.kd_nms_per_rad * qd)
                .clamp(-g.effort_limit_nm, g.effort_limit_nm);
        }
    }

    /// Fills `s` with the current state.
    pub(crate) fn sensors(&self, model: &RobotModel, cfg: &SimConfig, s: &mut Sensors) {
        s.time_secs = self.time_secs;
        let nb = self.body_handles.len();
        // Whole-body quantities.
        let mut m_tot = 0.0f32;
        let mut c = Vector::ZERO;
        let mut p = Vector::ZERO;
        for h in &self.body_handles {
            let Some(rb) = self.bodies.get(*h) else {
                continue;
            };
            let m = rb.mass();
            m_tot += m;
            c += rb.center_of_mass() * m;
            p += rb.linvel() * m;
        }
        let com = if m_tot > 0.0 { c / m_tot } else { Vector::ZERO };
        let mut l = Vector::ZERO;
        for (i, h) in self.body_handles.iter().enumerate() {
            let Some(rb) = self.bodies.get(*h) else {
                continue;
            };
            let r = rb.center_of_mass() - com;
            l += r.cross(rb.linvel() * rb.mass());
            if let Some(ib) = self.inertia_body.get(i) {
                let iw = crate::math::mat_from(&rotate_inertia(*rb.rotation(), ib));
                l += iw.mul_vec3(rb.angvel());
            }
        }
        s.total_mass_kg = m_tot;
        s.com_world_m = to_arr(com);
        s.linear_momentum_world_kgmps = to_arr(p);
        s.angular_momentum_com_world_kgm2ps = to_arr(l);

        // Base.
        if let Some(rb) = self.body_handles.first().and_then(|h| self.bodies.get(*h)) {
            let pose = rb.position();
            let rot = pose.rotation;
            let w = rb.angvel();
            let v_origin = rb.linvel() + w.cross(pose.translation - rb.center_of_mass());
            s.base_pos_world_m = to_arr(pose.translation);
            s.base_quat_world_xyzw = rot.to_array();
            s.base_linvel_world_mps = to_arr(v_origin);
            s.base_angvel_world_radps = to_arr(w);
            s.base_linvel_body_mps = to_arr(rot.inverse() * v_origin);
            s.base_angvel_body_radps = to_arr(rot.inverse() * w);
            s.projected_gravity_body = to_arr(rot.inverse() * Vector::new(0.0, 0.0, -1.0));
            let imu_rot = model
                .imu_site
                .and_then(|i| model.sites.get(i))
                .filter(|site| site.body == 0)
                .map(|site| crate::math::to_quat(site.body_from_site.rotation_xyzw))
                .unwrap_or(Rotation::IDENTITY);
            s.imu_angvel_radps = to_arr((rot * imu_rot).inverse() * w);
        }

        // Joints.
        let nj = model.joints.len();
        s.joint_pos_rad.resize(nj, 0.0);
        s.joint_vel_radps.resize(nj, 0.0);
        s.joint_torque_nm.resize(nj, 0.0);
        s.joint_target_rad.clone_from(&self.targets_rad);
        if let Some(mb) = self.mb.and_then(|i| self.multibody_joints.get_multibody(i)) {
            let v = mb.generalized_velocity();
            for (ji, &(lid, dof)) in self.joint_links.iter().enumerate() {
                let q = mb.link(lid).map(|l| l.joint().coords()[3]).unwrap_or(0.0);
                let qd = v.get(dof).copied().unwrap_or(0.0);
                self.write_joint(s, ji, q, qd);
            }
        }

        for (ji, h) in self.hinges.iter().enumerate() {
            let (Some(rb1), Some(rb2)) = (self.bodies.get(h.parent), self.bodies.get(h.child))
            else {
                continue;
            };
            let world_from_j1 = *rb1.position() * h.parent_from_joint;
            let world_from_j2 = *rb2.position() * h.child_from_joint;
            // Relative rotation of the child's joint frame in the parent's; the locked axes keep
            // it a rotation about x.
            let rel = world_from_j1.rotation.inverse() * world_from_j2.rotation;
            let (x, w) = if rel.w < 0.0 {
                (-rel.x, -rel.w)
            } else {
                (rel.x, rel.w)
            };
            let q = 2.0 * x.atan2(w);
            let axis_world = world_from_j1.rotation * Vector::X;
            let qd = (rb2.angvel() - rb1.angvel()).dot(axis_world);
            self.write_joint(s, ji, q, qd);
        }

        // Contacts.
        let mut force = vec![Vector::ZERO; nb];
        let mut torque_about_origin = vec![Vector::ZERO; nb];
        let mut touching = vec![false; nb];
        if let Some(g) = self.ground {
            let inv_dt = if self.last_dt > 0.0 {
                1.0 / self.last_dt
            } else {
                0.0
            };
            for pair in self.narrow_phase.contact_pairs_with(g) {
                let (robot_c, robot_is_1) = if pair.collider1 == g {
                    (pair.collider2, false)
                } else {
                    (pair.collider1, true)
                };
                let Some(col) = self.colliders.get(robot_c) else {
                    continue;
                };
                let bi = col.user_data as usize;
                if bi >= nb {
                    continue;
                }
                let robot_pose = *col.position();
                for m in pair.solver_manifolds() {
                    // The normal points from collider 1 to collider 2; the impulse pushes them apart.
                    let n = m.data.normal;
                    let sign = if robot_is_1 { -1.0 } else { 1.0 };
                    for pt in &m.points {
                        let imp = pt.data.impulse;
                        // The friction impulse is stored as applied to collider 2 (checked against
                        // dp/dt = ΣF in the tests), the opposite convention of the normal one.
                        let f = (n * imp * sign - pt.data.warmstart_tangent_world * sign) * inv_dt;
                        if imp > 0.0 {
                            if let Some(t) = touching.get_mut(bi) {
                                *t = true;
                            }
                        }
                        let local = if robot_is_1 { pt.local_p1 } else { pt.local_p2 };
                        let pw = robot_pose * local;
                        if let Some(x) = force.get_mut(bi) {
                            *x += f;
                        }
                        if let Some(x) = torque_about_origin.get_mut(bi) {
                            *x += pw.cross(f);
                        }
                    }
                }
            }
        }
        s.body_ground_contact = touching;
        s.feet.resize(model.foot_sites.len(), FootSensor::default());
        for (fs, &si) in s.feet.iter_mut().zip(&model.foot_sites) {
            let Some(site) = model.sites.get(si) else {
                continue;
            };
            let Some(rb) = self
                .body_handles
                .get(site.body)
                .and_then(|h| self.bodies.get(*h))
            else {
                continue;
            };
            let wp = *rb.position() * to_pose(&site.body_from_site);
            let f = force.get(site.body).copied().unwrap_or(Vector::ZERO);
            let t0 = torque_about_origin
                .get(site.body)
                .copied()
                .unwrap_or(Vector::ZERO);
            fs.site.clone_from(&site.name);
            fs.pos_world_m = to_arr(wp.translation);
            fs.quat_world_xyzw = wp.rotation.to_array();
            fs.contact_force_world_n = to_arr(f);
            fs.contact_torque_world_nm = to_arr(t0 - wp.translation.cross(f));
            fs.in_contact = f.z > cfg.contact_threshold_n;
        }
        s.hand_pos_world_m.clear();
        for &si in &model.hand_sites {
            let Some(site) = model.sites.get(si) else {
                continue;
            };
            let Some(rb) = self
                .body_handles
                .get(site.body)
                .and_then(|h| self.bodies.get(*h))
            else {
                continue;
            };
            s.hand_pos_world_m.push(to_arr(
                *rb.position() * Vector::from(site.body_from_site.translation_m),
            ));
        }
        s.non_finite = !(s
            .base_pos_world_m
            .iter()
            .chain(&s.linear_momentum_world_kgmps)
            .all(|x| x.is_finite())
            && s.joint_pos_rad
                .iter()
                .chain(&s.joint_vel_radps)
                .all(|x| x.is_finite()));
    }
}

/// Link id of a rigid body in a multibody.
fn multibody_joints_link_id(
    _bodies: &RigidBodySet,
    h: RigidBodyHandle,
    mb: &rapier3d::dynamics::Multibody,
) -> Option<usize> {
    mb.links()
        .position(|l| l.rigid_body_handle() == h)
        .and_then(|pos| mb.links().nth(pos).map(|l| l.link_id()))
}
