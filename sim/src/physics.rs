//! The physics stage on rapier3d: one small world per grasp with a kinematic hand and
//! two fingers on prismatic joints driven by force-based motors, the object as dynamic
//! convex pieces; then the protocol: close (gravity off), gravity on (optional), a
//! linear then an angular acceleration of the hand.

use capgrasp_models::Gripper;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{ClosingMode, GravityMode, GripperShape, ObjectShape, PhysicsConfig};
use crate::convert;
use crate::hand_mesh;
use crate::mesh::{Environment, ObjectMesh};

/// How the object moved, as ACRONYM reports it (m and rad).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectMotion {
    /// Displacement of the object's centre of mass in the world while closing.
    pub closing_linear: f64,
    /// Rotation of the object in the world while closing.
    pub closing_angular: f64,
    /// Displacement relative to the hand from closed to the end (or loss).
    pub shaking_linear: f64,
    /// Rotation relative to the hand from closed to the end (or loss).
    pub shaking_angular: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhysicsVerdict {
    /// Still between the fingers and near the hand at the end.
    Held,
    /// After closing, a finger does not touch the object (or the fingers met).
    NoGrip,
    /// The object left the fingers or moved too far from the hand.
    Lost,
    /// The object stayed in contact but slipped more than `max_slip`.
    Slipped,
}

/// A pose as serialised in replays: `{"q":[w,x,y,z],"p":[x,y,z]}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    pub q: [f64; 4],
    pub p: [f64; 3],
}

impl PoseRecord {
    fn from_pose(p: &Pose) -> Self {
        let iso = convert::to_iso(p);
        let q = iso.rotation.quaternion();
        Self {
            q: [q.w, q.i, q.j, q.k],
            p: iso.translation.vector.into(),
        }
    }
}

/// One recorded instant of a replay (object frame of the evaluation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub t: f64,
    pub phase: Phase,
    pub hand: PoseRecord,
    /// Poses of the +x and -x finger bodies (box centres).
    pub fingers: [PoseRecord; 2],
    pub object: PoseRecord,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Close,
    Hold,
    ShakeLinear,
    ShakeAngular,
}

/// A replay for the viewer: the shapes once, the poses over time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub dt: f64,
    /// Half extents of the palm and finger boxes, and the palm box centre in the hand frame.
    pub palm_half_extents: [f64; 3],
    pub palm_center: [f64; 3],
    pub finger_half_extents: [f64; 3],
    pub frames: Vec<Frame>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhysicsResult {
    pub verdict: PhysicsVerdict,
    /// Distance between the pads after closing, m.
    pub closing_width: f64,
    pub motion: ObjectMotion,
    /// Simulated steps (early exit makes this shorter than the protocol).
    pub steps: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Trajectory>,
}

impl PhysicsResult {
    pub fn held(&self) -> bool {
        self.verdict == PhysicsVerdict::Held
    }
}

const HAND_GROUP: Group = Group::GROUP_1;
const OBJECT_GROUP: Group = Group::GROUP_2;
const ENV_GROUP: Group = Group::GROUP_3;

struct World {
    w: PhysicsWorld,
    hand: RigidBodyHandle,
    fingers: [RigidBodyHandle; 2],
    joints: [ImpulseJointHandle; 2],
    finger_colliders: [ColliderHandle; 2],
    object: RigidBodyHandle,
    object_colliders: Vec<ColliderHandle>,
}

impl World {
    fn build(
        object: &ObjectMesh,
        environment: Option<&Environment>,
        gripper: &Gripper,
        cfg: &PhysicsConfig,
        grasp: &Isometry3<f64>,
    ) -> Self {
        let mut w = PhysicsWorld::new();
        w.gravity = Vector::ZERO;
        w.integration_parameters.dt = cfg.dt as f32;
        w.integration_parameters.length_unit = cfg.length_unit as f32;
        w.integration_parameters.num_solver_iterations = cfg.solver_iterations;
        w.integration_parameters.num_internal_pgs_iterations = cfg.internal_iterations;
        // rapier's automatic CCD sweeps fast dynamic bodies against fixed colliders only
        // (no body here asks for more), and building each sweep computes every convex
        // piece's mass properties: without an environment it is pure cost (a third of
        // the physics time), so it is off; with one it stays on.
        if environment.is_none() {
            w.integration_parameters.max_ccd_substeps = 0;
        }
        w.integration_parameters.contact_softness = SpringCoefficients {
            natural_frequency: cfg.contact_frequency as f32,
            damping_ratio: cfg.contact_damping_ratio as f32,
        };
        let hand_pose = convert::pose(grasp);
        let hand_groups =
            InteractionGroups::new(HAND_GROUP, OBJECT_GROUP, InteractionTestMode::And);
        let hand = w
            .bodies
            .insert(RigidBodyBuilder::kinematic_position_based().pose(hand_pose));
        let palm = &gripper.palm;
        // ACRONYM's collision-mesh pieces (hulls about each body's origin), or boxes.
        let pieces = match cfg.hand_shape {
            GripperShape::CollisionMesh => hand_mesh::pieces_for(gripper),
            GripperShape::Boxes => None,
        };
        let hull = |points: &[Vector], origin: Vector| {
            let local: Vec<Vector> = points.iter().map(|p| *p - origin).collect();
            ColliderBuilder::convex_hull(&local)
        };
        let palm_collider = pieces
            .and_then(|p| hull(&p.palm, Vector::ZERO))
            .unwrap_or_else(|| {
                ColliderBuilder::cuboid(
                    palm.half_extents[0] as f32,
                    palm.half_extents[1] as f32,
                    palm.half_extents[2] as f32,
                )
                .translation(Vector::new(
                    palm.center[0] as f32,
                    palm.center[1] as f32,
                    palm.center[2] as f32,
                ))
            })
            .friction(cfg.friction as f32)
            .collision_groups(hand_groups);
        w.colliders
            .insert_with_parent(palm_collider, hand, &mut w.bodies);

        let mut fingers = [hand; 2];
        let mut joints = [ImpulseJointHandle::invalid(); 2];
        let mut finger_colliders = [ColliderHandle::invalid(); 2];
        let f = &gripper.finger;
        let open = gripper.max_opening;
        let gain = closing_gain(cfg);
        for (k, side) in [1.0f64, -1.0].into_iter().enumerate() {
            let b = gripper.finger_box(side, open);
            let local = Vector::new(b.center[0] as f32, b.center[1] as f32, b.center[2] as f32);
            let body = RigidBodyBuilder::dynamic()
                .pose(hand_pose * Pose::from_translation(local))
                .gravity_scale(0.0)
                .can_sleep(false);
            let fh = w.bodies.insert(body);
            let c = pieces
                .and_then(|p| {
                    let points = if side > 0.0 {
                        &p.finger_plus
                    } else {
                        &p.finger_minus
                    };
                    hull(points, local)
                })
                .unwrap_or_else(|| {
                    ColliderBuilder::cuboid(
                        b.half_extents[0] as f32,
                        b.half_extents[1] as f32,
                        b.half_extents[2] as f32,
                    )
                })
                .mass(cfg.finger_mass as f32)
                .friction(cfg.friction as f32)
                .collision_groups(hand_groups);
            finger_colliders[k] = w.colliders.insert_with_parent(c, fh, &mut w.bodies);
            // Joint coordinate: the finger centre's x in the hand frame.
            let outer = (open / 2.0 + f.thickness / 2.0) as f32;
            let inner = (f.thickness / 2.0) as f32;
            let limits = if side > 0.0 {
                [inner, outer]
            } else {
                [-outer, -inner]
            };
            let joint = PrismaticJointBuilder::new(Vector::X)
                .local_anchor1(Vector::new(0.0, 0.0, local.z))
                .limits(limits)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity((-side * cfg.closing_speed) as f32, gain)
                .motor_max_force(cfg.grip_force as f32)
                .contacts_enabled(false);
            joints[k] = w.impulse_joints.insert(hand, fh, joint, true);
            fingers[k] = fh;
        }

        // Mass properties of the closed mesh (ACRONYM's mass: volume x density); the
        // convex pieces overestimate the volume of thin and concave parts.
        let mesh_mass = object.mass_properties(cfg.density);
        let region = hand_region(gripper, cfg, grasp);
        let local = match (cfg.object_shape, mesh_mass) {
            (ObjectShape::LocalTrimesh, Some(_)) => local_trimesh(object, &region),
            _ => None,
        };
        let mut body = RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .linear_damping(cfg.closing_damping as f32)
            .angular_damping(cfg.closing_damping as f32);
        if let Some(mass) = mesh_mass {
            body = body.additional_mass_properties(mass);
        }
        // Held in place while closing (see `ClosingMode`); made dynamic once closed.
        if cfg.closing_mode == ClosingMode::FixedUntilClosed {
            body.body_type = RigidBodyType::Fixed;
        }
        let object_body = w.bodies.insert(body);
        let object_groups = InteractionGroups::new(
            OBJECT_GROUP,
            HAND_GROUP | ENV_GROUP,
            InteractionTestMode::And,
        );
        let mut object_colliders = Vec::new();
        if let Some(mesh) = local {
            let c = ColliderBuilder::new(SharedShape::new(mesh))
                .mass_properties(MassProperties::default())
                .friction(cfg.friction as f32)
                .collision_groups(InteractionGroups::new(
                    OBJECT_GROUP,
                    HAND_GROUP,
                    InteractionTestMode::And,
                ));
            object_colliders.push(
                w.colliders
                    .insert_with_parent(c, object_body, &mut w.bodies),
            );
        }
        // Convex pieces: the whole object (convex_pieces mode, or a fallback), or only
        // against the environment next to the local trimesh. Without an environment,
        // pieces out of the hand's reach are left out (they never touch the hand and
        // the mass comes from the mesh): fewer pairs for the broad and narrow phase.
        let pieces_touch_hand = object_colliders.is_empty();
        if pieces_touch_hand || environment.is_some() {
            let groups = if pieces_touch_hand {
                object_groups
            } else {
                InteractionGroups::new(OBJECT_GROUP, ENV_GROUP, InteractionTestMode::And)
            };

            let prune = mesh_mass.is_some() && environment.is_none();
            for (pose, shape) in object
                .convex_pieces_at(object.vhacd_resolution(cfg.vhacd_voxel_size))
                .iter()
            {
                if prune && !shape.compute_aabb(pose).intersects(&region) {
                    continue;
                }
                let c = ColliderBuilder::new(shape.clone()).position(*pose);
                // Massless pieces when the mesh gives the mass: an explicit zero skips
                // rapier's per-collider mass computation (a hull-to-trimesh conversion).
                let c = match mesh_mass {
                    Some(_) => c.mass_properties(MassProperties::default()),
                    None => c.density(cfg.density as f32),
                };
                let c = c.friction(cfg.friction as f32).collision_groups(groups);
                let h = w
                    .colliders
                    .insert_with_parent(c, object_body, &mut w.bodies);
                if pieces_touch_hand {
                    object_colliders.push(h);
                }
            }
        }
        if let Some(env) = environment {
            let fixed = w.bodies.insert(RigidBodyBuilder::fixed());
            let c = ColliderBuilder::new(SharedShape::new(env.trimesh().clone()))
                .friction(cfg.friction as f32)
                .collision_groups(InteractionGroups::new(
                    ENV_GROUP,
                    OBJECT_GROUP,
                    InteractionTestMode::And,
                ));
            w.colliders.insert_with_parent(c, fixed, &mut w.bodies);
        }
        // Mass properties now, not at the first step: the closing motion is measured
        // from the centre of mass before it.
        let colliders = &w.colliders;
        w.bodies[object_body].recompute_mass_properties_from_colliders(colliders);
        Self {
            w,
            hand,
            fingers,
            joints,
            finger_colliders,
            object: object_body,
            object_colliders,
        }
    }

    /// Finger centre x in the hand frame.
    fn finger_x(&self, k: usize) -> f64 {
        let hand = self.pose(self.hand);
        hand.inverse_transform_point(self.pose(self.fingers[k]).translation)
            .x as f64
    }

    /// Switch from closing to holding: both fingers become springs about the current
    /// midpoint, pre-loaded to the grip force.
    fn hold(&mut self, cfg: &PhysicsConfig) {
        let k = cfg.hold_stiffness;
        let preload = cfg.grip_force / k;
        let mass = cfg.finger_mass.max(1e-3);
        let damping = 2.0 * (k * mass).sqrt();
        for (i, side) in [1.0f64, -1.0].into_iter().enumerate() {
            let target = self.finger_x(i) - side * preload;
            if let Some(j) = self.w.impulse_joints.get_mut(self.joints[i], true) {
                j.data
                    .set_motor_position(JointAxis::LinX, target as f32, k as f32, damping as f32)
                    .set_motor_max_force(JointAxis::LinX, (4.0 * cfg.grip_force) as f32);
            }
        }
    }

    /// The finger stops where it is: its motor holds zero velocity with the closing
    /// gain, so it neither pushes into the held object nor backs off.
    fn stop_finger(&mut self, k: usize, cfg: &PhysicsConfig) {
        if let Some(j) = self.w.impulse_joints.get_mut(self.joints[k], true) {
            j.data
                .set_motor_velocity(JointAxis::LinX, 0.0, closing_gain(cfg));
        }
        self.w.bodies[self.fingers[k]].set_linvel(Vector::ZERO, true);
    }

    /// Both fingers touch the held object: it becomes a (damped) dynamic body and the
    /// fingers close on it again with the grip force, so it settles between the pads.
    fn release_object(&mut self, cfg: &PhysicsConfig) {
        self.w.bodies[self.object].set_body_type(RigidBodyType::Dynamic, true);
        for (k, side) in [1.0f64, -1.0].into_iter().enumerate() {
            if let Some(j) = self.w.impulse_joints.get_mut(self.joints[k], true) {
                j.data.set_motor_velocity(
                    JointAxis::LinX,
                    (-side * cfg.closing_speed) as f32,
                    closing_gain(cfg),
                );
            }
        }
    }

    fn touches(&self, finger: usize) -> bool {
        let fc = self.finger_colliders[finger];
        self.object_colliders.iter().any(|oc| {
            self.w
                .narrow_phase
                .contact_pair(fc, *oc)
                .is_some_and(|p| p.has_any_active_contact())
        })
    }

    fn pose(&self, h: RigidBodyHandle) -> Pose {
        *self.w.bodies[h].position()
    }

    /// From the pose and the local centre of mass: a fixed body's world centre of mass
    /// is not kept up to date.
    fn object_com(&self) -> Vector {
        let b = &self.w.bodies[self.object];
        b.position()
            .transform_point(b.mass_properties().local_mprops.local_com)
    }

    /// Distance between the pads, from the finger bodies in the hand frame.
    fn pad_width(&self, gripper: &Gripper) -> f64 {
        (self.finger_x(0) - self.finger_x(1)) - gripper.finger.thickness
    }

    fn frame(&self, t: f64, phase: Phase) -> Frame {
        Frame {
            t,
            phase,
            hand: PoseRecord::from_pose(&self.pose(self.hand)),
            fingers: [
                PoseRecord::from_pose(&self.pose(self.fingers[0])),
                PoseRecord::from_pose(&self.pose(self.fingers[1])),
            ],
            object: PoseRecord::from_pose(&self.pose(self.object)),
        }
    }
}

/// Gain of the closing velocity motors. The closing force saturates at max force once
/// the finger stops; the gain only has to make it saturate quickly.
fn closing_gain(cfg: &PhysicsConfig) -> f32 {
    (cfg.grip_force / cfg.closing_speed * 20.0) as f32
}

/// The region (object frame) the hand can touch during the protocol: the fingers' and
/// palm's reach grown by the allowed slip and a margin.
fn hand_region(gripper: &Gripper, cfg: &PhysicsConfig, grasp: &Isometry3<f64>) -> Aabb {
    let f = &gripper.finger;
    let grow = cfg.max_slip + 0.02;
    let hx = gripper.max_opening / 2.0 + f.thickness + grow;
    let hy = f.half_width.max(gripper.palm.half_extents[1]) + grow;
    let palm_top = gripper.palm.center[2] + gripper.palm.half_extents[2];
    let (z0, z1) = (palm_top - grow, f.z_max + grow);
    let corners = (0..8).map(|i| {
        let p = nalgebra::Point3::new(
            if i & 1 == 0 { -hx } else { hx },
            if i & 2 == 0 { -hy } else { hy },
            if i & 4 == 0 { z0 } else { z1 },
        );
        convert::point(&(grasp * p))
    });
    Aabb::from_points(corners)
}

/// The object's triangles in `region`, as a trimesh in the object frame; `None` when
/// nothing is there.
fn local_trimesh(object: &ObjectMesh, region: &Aabb) -> Option<TriMesh> {
    let mesh = object.trimesh();
    let mut remap = std::collections::HashMap::new();
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    for t in mesh.bvh().intersect_aabb(region) {
        let tri = mesh.indices()[t as usize];
        let mut out = [0u32; 3];
        for (k, v) in tri.iter().enumerate() {
            out[k] = *remap.entry(*v).or_insert_with(|| {
                vertices.push(mesh.vertices()[*v as usize]);
                (vertices.len() - 1) as u32
            });
        }
        indices.push(out);
    }
    if indices.is_empty() {
        return None;
    }
    // Internal-edge fixing keeps a pad sliding over the patch from catching on the
    // edges between its triangles; it needs a clean topology, so fall back without it.
    let local = TriMesh::with_flags(
        vertices.clone(),
        indices.clone(),
        TriMeshFlags::FIX_INTERNAL_EDGES,
    )
    .or_else(|_| TriMesh::new(vertices, indices))
    .ok()?;
    Some(local)
}

/// Position along a bang-bang profile: accelerate at `a` for half of `total`, brake for
/// the other half (ends at rest).
fn bang_bang(a: f64, total: f64, t: f64) -> f64 {
    let h = total / 2.0;
    if t <= h {
        0.5 * a * t * t
    } else {
        let u = (t - h).min(h);
        0.5 * a * h * h + a * h * u - 0.5 * a * u * u
    }
}

/// Simulates one grasp (gripper pose in the object frame).
pub fn simulate(
    object: &ObjectMesh,
    environment: Option<&Environment>,
    gripper: &Gripper,
    cfg: &PhysicsConfig,
    grasp: &Isometry3<f64>,
    record: bool,
) -> PhysicsResult {
    let mut world = World::build(object, environment, gripper, cfg, grasp);
    let dt = cfg.dt;
    let mut frames = Vec::new();
    let mut steps = 0usize;
    let mut t = 0.0;
    let record_frame =
        |world: &World, steps: usize, t: f64, phase: Phase, frames: &mut Vec<Frame>| {
            if record && steps.is_multiple_of(cfg.record_every) {
                frames.push(world.frame(t, phase));
            }
        };

    // Close with gravity off until both fingers stop (or the time runs out).
    let start_obj = world.pose(world.object);
    let start_com = world.object_com();
    let close_steps = (cfg.close_time / dt).ceil() as usize;
    let mut still = 0usize;
    let mut fixed = cfg.closing_mode == ClosingMode::FixedUntilClosed;
    let mut stopped = [false; 2];
    let mut released_at = 0usize;
    for i in 0..close_steps {
        record_frame(&world, steps, t, Phase::Close, &mut frames);
        world.w.step();
        steps += 1;
        t += dt;
        if fixed {
            // Each finger stops where it first touches the held object (no pushing into
            // it); once both have, the object is released and the fingers close on it.
            for (k, done) in stopped.iter_mut().enumerate() {
                if !*done && world.touches(k) {
                    *done = true;
                    world.stop_finger(k, cfg);
                }
            }
            if stopped[0] && stopped[1] {
                world.release_object(cfg);
                fixed = false;
                released_at = i;
                still = 0;
                continue;
            }
        }
        let hand = world.pose(world.hand);
        let moving = world.fingers.iter().any(|f| {
            let v = world.w.bodies[*f].linvel();
            hand.rotation.inverse().mul_vec3(v).x.abs() > 0.002
        });
        still = if moving || i < released_at + 5 {
            0
        } else {
            still + 1
        };
        if still >= 6 {
            break;
        }
    }
    let closing_width = world.pad_width(gripper).max(0.0);
    let closed_obj = world.pose(world.object);
    let closed_com = world.object_com();
    let hand_closed = world.pose(world.hand);
    let rel_closed = hand_closed.inv_mul(&closed_obj);
    let mut motion = ObjectMotion {
        closing_linear: (closed_com - start_com).length() as f64,
        closing_angular: start_obj.rotation.angle_between(closed_obj.rotation) as f64,
        ..Default::default()
    };
    let trajectory = |frames: Vec<Frame>| {
        record.then(|| Trajectory {
            dt,
            palm_half_extents: gripper.palm.half_extents,
            palm_center: gripper.palm.center,
            finger_half_extents: gripper.finger_box(1.0, gripper.max_opening).half_extents,
            frames,
        })
    };
    let finish = |verdict, motion, steps, frames| PhysicsResult {
        verdict,
        closing_width,
        motion,
        steps,
        trajectory: trajectory(frames),
    };
    if !(world.touches(0) && world.touches(1)) || closing_width < 1e-3 {
        return finish(PhysicsVerdict::NoGrip, motion, steps, frames);
    }

    world.hold(cfg);
    let body = &mut world.w.bodies[world.object];
    body.set_linear_damping(0.0);
    body.set_angular_damping(0.0);
    if let GravityMode::AfterClosing { vector } = cfg.gravity {
        world.w.gravity = convert::vec(&Vector3::from(vector));
    }
    let hand0 = convert::to_iso(&hand_closed);
    let center_local = gripper.grasp_center();
    let approach = hand0.rotation * Vector3::z();
    let y_axis = hand0.rotation * Vector3::y();
    let center_world = hand0 * center_local;
    let hold = (cfg.hold_time / dt).round() as usize;
    let lin = (cfg.shake_linear_time / dt).round() as usize;
    let ang = (cfg.shake_angular_time / dt).round() as usize;
    let lin_end = -approach
        * bang_bang(
            cfg.shake_linear_accel,
            cfg.shake_linear_time,
            cfg.shake_linear_time,
        );
    let mut lost_contact = 0usize;
    let mut lost = false;
    let total = hold + lin + ang;
    for i in 0..total {
        let (phase, target) = if i < hold {
            (Phase::Hold, hand0)
        } else if i < hold + lin {
            let s = bang_bang(
                cfg.shake_linear_accel,
                cfg.shake_linear_time,
                (i + 1 - hold) as f64 * dt,
            );
            (
                Phase::ShakeLinear,
                Translation3::from(-approach * s) * hand0,
            )
        } else {
            let th = bang_bang(
                cfg.shake_angular_accel,
                cfg.shake_angular_time,
                (i + 1 - hold - lin) as f64 * dt,
            );
            let c = center_world + lin_end;
            let rot = Isometry3::rotation_wrt_point(
                UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(y_axis), th),
                c,
            );
            (
                Phase::ShakeAngular,
                rot * Translation3::from(lin_end) * hand0,
            )
        };
        record_frame(&world, steps, t, phase, &mut frames);
        world.w.bodies[world.hand].set_next_kinematic_position(convert::pose(&target));
        world.w.step();
        steps += 1;
        t += dt;
        // Early exit: far from the hand, or out of touch with both fingers for a while.
        if i % 4 == 3 {
            let hand = world.pose(world.hand);
            let center = hand.transform_point(convert::point(&center_local));
            if (world.object_com() - center).length() as f64 > cfg.lost_distance {
                lost = true;
                break;
            }
            if world.touches(0) || world.touches(1) {
                lost_contact = 0;
            } else {
                lost_contact += 4;
                if lost_contact as f64 * dt > 0.05 {
                    lost = true;
                    break;
                }
            }
        }
    }
    let hand_end = world.pose(world.hand);
    let rel_end = hand_end.inv_mul(&world.pose(world.object));
    let com_rel = |hand: &Pose, com: Vector| hand.inverse_transform_point(com);
    motion.shaking_linear = (com_rel(&hand_end, world.object_com())
        - com_rel(&hand_closed, closed_com))
    .length() as f64;
    motion.shaking_angular = rel_closed.rotation.angle_between(rel_end.rotation) as f64;
    let verdict = if lost || !(world.touches(0) && world.touches(1)) {
        PhysicsVerdict::Lost
    } else if motion.shaking_linear > cfg.max_slip {
        PhysicsVerdict::Slipped
    } else {
        PhysicsVerdict::Held
    };
    if record {
        frames.push(world.frame(t, Phase::ShakeAngular));
    }
    finish(verdict, motion, steps, frames)
}
