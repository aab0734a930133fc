//! Every parameter of an evaluation, with documented defaults (serde: missing fields
//! take the default, so `{}` is the default config).

use capgrasp_models::Gripper;
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Which stages judge the grasps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// parry3d only: collision, contacts, friction cone.
    Analytic,
    /// rapier3d for every collision-free grasp that closes on something.
    Physics,
    /// Analytic first; grasps that pass it (or only its collision and contact tests,
    /// see [`EvalConfig::physics_needs_friction`]) go on to physics.
    #[default]
    Both,
}

impl std::str::FromStr for Stage {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "analytic" => Ok(Self::Analytic),
            "physics" => Ok(Self::Physics),
            "both" => Ok(Self::Both),
            _ => Err(format!(
                "unknown stage {s:?}: use analytic, physics or both"
            )),
        }
    }
}

/// Gravity during the physics protocol.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum GravityMode {
    /// No gravity at any time (the shake alone tests the grasp), as several Isaac Gym
    /// evaluators and ACRONYM-style checks do.
    Off,
    /// The paper's protocol: off while closing, then this acceleration (object frame,
    /// m/s^2) during hold and shake.
    AfterClosing { vector: [f64; 3] },
}

impl Default for GravityMode {
    fn default() -> Self {
        GravityMode::AfterClosing {
            vector: [0.0, 0.0, -9.81],
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactNormal {
    /// The patch's hit normal best aligned with the closing axis.
    #[default]
    Best,
    /// The patch's mean hit normal.
    Mean,
}

/// The shapes of the open gripper in the analytic collision test.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperShape {
    /// ACRONYM's collision mesh of the Panda (three convex pieces inside the gripper
    /// boxes, tested exactly where a box touches the object); other grippers use boxes.
    #[default]
    CollisionMesh,
    /// The palm and finger boxes only.
    Boxes,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnalyticConfig {
    /// Shapes of the open gripper for the collision test. Default `collision_mesh`:
    /// ACRONYM's grasps were checked against that mesh, whose fingers narrow towards the
    /// tip; boxes call rims and handles collisions that the real fingers clear.
    pub gripper_shape: GripperShape,
    /// Rays across each pad: (along y, along z). Default 5 x 9.
    pub ray_grid: [usize; 2],
    /// Rays that land within this distance (m) of the first contact form the contact
    /// patch (pad and object compliance). Default 0.002.
    pub contact_tolerance: f64,
    /// Friction coefficient of the antipodal test. Default 1.0 (ACRONYM's).
    pub friction: f64,
    /// The friction values swept for `min_mu_grid`, ascending. Default 0.2, 0.4 .. 1.2
    /// as graspnetAPI does.
    pub mu_sweep: Vec<f64>,
    /// The open gripper may come this close (m) to the object without counting as a
    /// collision: negative values shrink the gripper. Default 0.0.
    pub collision_margin: f64,
    /// An object that fills the opening (the two pads' travels to first contact add up
    /// to less than twice this, m) touches the open fingers: a collision. FleX (ACRONYM's
    /// labels) keeps a collision distance of a few millimetres, and a grasp whose object
    /// barely fits the opening fails there. Default 0.004.
    pub min_pad_clearance: f64,
    /// Except when both pads press on a broad patch: an object that fills the opening
    /// but lies flat against both pads (at least this fraction of each pad's rays within
    /// `contact_tolerance` of its first contact) is squeezed, not pushed out by the open
    /// fingers' edges. Default 0.26 (12 of the 45 rays); 1.0 or more turns the
    /// exception off. Calibrated on ACRONYM's mug (see docs/simulation.md).
    pub filled_opening_min_patch: f64,
    /// The flat-lying exception also needs each pad's patch centred across the pad:
    /// its mean within this distance (m) of the pad's centre line (gripper y = 0). A
    /// patch off to one side lies on the finger's edge, and an object that fills the
    /// opening is pushed out there. Default 0.005 (the middle three of the five ray
    /// columns, the pad is +-0.0105 wide); calibrated on ACRONYM's mug (see
    /// docs/simulation.md); 0.0105 or more keeps every flat-lying patch.
    pub filled_opening_max_offset: f64,
    /// Ray hits on a face whose normal is more than this (degrees) from the closing
    /// axis do not stop the pad when it has other hits: a face almost parallel to the
    /// pad's motion lets the pad slide along it, pushing the object sideways, until the
    /// pad meets a face it presses on. Default 78; 90 or more keeps every hit.
    /// Chosen on ACRONYM's labels (see docs/simulation.md).
    pub grazing_angle_deg: f64,
    /// When at least this fraction of a pad's ray hits lie on faces it can press
    /// (normal within the friction cone of the closing axis at `friction`), only those
    /// hits stop it: the others are edges, bevels and side faces that the
    /// free-floating object turns off as the pads close (ACRONYM records turns of
    /// 0.2-0.4 rad while closing), so the pad settles onto the faces it presses.
    /// Default 0.6, chosen on the even half of ACRONYM's labels (see
    /// docs/simulation.md); values above 1 turn it off.
    pub min_pressable_fraction: f64,
    /// How a pad's contact normal is taken from its patch of ray hits: `best`, the hit
    /// normal most aligned with the closing axis (a flat pad settles on an edge or a
    /// facet it straddles), or `mean`, the patch's mean normal. Default `best`.
    pub contact_normal: ContactNormal,
    /// Perturbed copies of each grasp for the robust quality (position sigma 2 mm,
    /// rotation sigma 3 degrees), each closed with a 3 x 3 ray grid per pad. Default 4;
    /// 0 makes the quality the single-grasp margin.
    pub quality_samples: usize,
    /// Settling: a grasp whose nominal contacts fail the friction test passes when at
    /// least this fraction of its `quality_samples` perturbed copies (at least one) are
    /// antipodal at `friction`. The object is free-floating while the fingers close:
    /// the first pad pushes and turns it by millimetres and degrees (ACRONYM records
    /// this motion during closing), so contacts that just miss the friction cone may
    /// settle into ones that hold. Values above 1 turn it off (the nominal test alone).
    /// Default 0.75 (3 of the 4 copies), calibrated on ACRONYM's labels (see
    /// docs/simulation.md).
    pub settle_min_fraction: f64,
    /// Narrowest closing width (m) treated as a real grasp: closing below it means the
    /// fingers met (almost) nothing. Default 0.001.
    pub min_closing_width: f64,
}

impl Default for AnalyticConfig {
    fn default() -> Self {
        Self {
            gripper_shape: GripperShape::CollisionMesh,
            ray_grid: [5, 9],
            contact_tolerance: 0.002,
            friction: 1.0,
            mu_sweep: vec![0.2, 0.4, 0.6, 0.8, 1.0, 1.2],
            collision_margin: 0.0,
            min_pad_clearance: 0.004,
            filled_opening_min_patch: 0.26,
            filled_opening_max_offset: 0.005,
            grazing_angle_deg: 78.0,
            min_pressable_fraction: 0.6,
            contact_normal: ContactNormal::Best,
            quality_samples: 4,
            settle_min_fraction: 0.75,
            min_closing_width: 0.001,
        }
    }
}

/// How the physics stage represents the object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectShape {
    /// The object's own triangles near the hand (a local trimesh on the dynamic body,
    /// against box fingers and palm), with the mass properties of the whole closed mesh.
    /// Thin parts (rims, handles) keep their real thickness, but on ACRONYM's examples
    /// it agreed worse (objects lost while shaking) and ran slower: not the default.
    LocalTrimesh,
    /// VHACD convex pieces of the whole object (coarse on thin parts).
    #[default]
    ConvexPieces,
}

/// What the object does while the fingers close (gravity is off then in any case).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClosingMode {
    /// The object is a free, damped dynamic body while closing: the first pad pushes
    /// it until the other arrives; with enough solver substeps it is barely moved,
    /// as in FleX.
    #[default]
    Free,
    /// The object is held in place until both fingers have stopped on it, then it
    /// becomes dynamic under the squeeze: FleX's free object is barely pushed by its
    /// fingers. Measured worse than `free` (mug 0.75 / table 0.76 against 0.90 / 0.79
    /// on 400 grasps each, 16 substeps): released at the first touch, the object has
    /// not settled between the pads and is squeezed out.
    FixedUntilClosed,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    /// The object while closing. Default `free`.
    pub closing_mode: ClosingMode,
    /// VHACD voxel size (m) of the object's convex pieces (`convex_pieces`, and
    /// against an environment); the resolution along the object's longest side is
    /// kept within 64..=320. Default 0.0008: at parry's default (64 voxels, 3 mm on
    /// ACRONYM's 20 cm table) the pieces were a third bigger than the table's 2 cm
    /// feet and legs and the pads slid off them (physics agreement 0.77 against 0.82,
    /// see docs/simulation.md). Decomposed once per object and resolution: about 6 s
    /// for the table at 0.8 mm (249 voxels), 2 s for the mug (126), 0.3 s at 64.
    pub vhacd_voxel_size: f64,
    /// The hand's colliders: ACRONYM's collision-mesh pieces as convex hulls (the
    /// fingers narrow towards their tips) or the gripper boxes. Default `boxes`
    /// ; `collision_mesh` agreed worse (measured in docs/simulation.md).
    pub hand_shape: GripperShape,
    /// The object's collision shape. Default `convex_pieces`. With a local trimesh and an environment the
    /// convex pieces are added too (they alone touch the environment: rapier makes no
    /// contacts between two trimeshes).
    pub object_shape: ObjectShape,
    /// Time step, s. Default 1/240.
    pub dt: f64,
    /// rapier's `length_unit`: the typical object size in metres (sets the allowed
    /// penetration and sleep thresholds). Default 0.1.
    pub length_unit: f64,
    /// Solver iterations per step (rapier's substeps). Default 16: the pads squeeze a
    /// 13 g mug with 70 N, a stiff problem; with 4 the first pad's contact was so soft
    /// and unconverged that it flung the object out before the other pad arrived
    /// (ACRONYM mug agreement 0.52 with 4, 0.84 with 12, 0.88-0.90 with 16; 24 adds
    /// little for 1.3x the time).
    pub solver_iterations: usize,
    /// Constraint (PGS) iterations inside each substep. Default 1 (rapier's).
    pub internal_iterations: usize,
    /// Natural frequency of rapier's soft contacts, Hz. Stiffer than rapier's default
    /// (30) so that a 70 N squeeze does not push the pads into a light object. Default 480.
    pub contact_frequency: f64,
    /// Damping ratio of the soft contacts. Default 5 (rapier's is 10).
    pub contact_damping_ratio: f64,
    /// Grip force per finger, N. Default 70 (Franka's continuous force).
    pub grip_force: f64,
    /// Closing speed target of each finger, m/s. Default 0.1.
    pub closing_speed: f64,
    /// Once closed, the fingers hold position like Franka's coupled fingers: each is a
    /// spring of this stiffness (N/m) pre-loaded to the grip force, around the closed
    /// midpoint, so the object cannot drag both fingers sideways. Default 20000.
    pub hold_stiffness: f64,
    /// Linear and angular damping (1/s) of the object while the fingers close, then 0:
    /// the first pad to touch a thin part (a handle, a rim) must not fling a weightless
    /// free-floating object out of the hand before the other pad arrives. Default 100.
    pub closing_damping: f64,
    /// Maximum closing time, s; closing also ends once the fingers stop. Default 0.5.
    pub close_time: f64,
    /// Object density, kg/m^3. Default 150 (ACRONYM).
    pub density: f64,
    /// Friction coefficient of object and fingers. Default 0.5: ACRONYM's FleX used 1.0,
    /// but with box fingers on convex pieces 1.0 holds grasps FleX loses (chosen on
    /// the even half of the ACRONYM examples: table 0.75 with 1.0, 0.77 with 0.5).
    pub friction: f64,
    /// Mass of each finger, kg. Default 0.05.
    pub finger_mass: f64,
    pub gravity: GravityMode,
    /// Hold with gravity (if any) before shaking, s. Default 0.1.
    pub hold_time: f64,
    /// Linear shake: acceleration magnitude (m/s^2) of the hand along its -approach
    /// (pulling the object away from the palm side it rests on), accelerating for
    /// half the phase and braking for the other half. Default 10.
    pub shake_linear_accel: f64,
    /// Linear shake duration, s. Default 0.3.
    pub shake_linear_time: f64,
    /// Angular shake: angular acceleration (rad/s^2) about the hand's y axis through
    /// the grasp centre, accelerating then braking. Default 40.
    pub shake_angular_accel: f64,
    /// Angular shake duration, s. Default 0.3.
    pub shake_angular_time: f64,
    /// Success needs the object's centre of mass to have moved less than this
    /// relative to the hand since the fingers closed, m. Default 0.03.
    pub max_slip: f64,
    /// The object is lost (early exit) once it is this far from the hand's grasp
    /// centre, m. Default 0.15.
    pub lost_distance: f64,
    /// Record poses every this many steps when a replay is asked for. Default 4.
    pub record_every: usize,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            closing_mode: ClosingMode::Free,
            vhacd_voxel_size: crate::mesh::DEFAULT_VHACD_VOXEL_SIZE,
            hand_shape: GripperShape::Boxes,
            object_shape: ObjectShape::ConvexPieces,
            dt: 1.0 / 240.0,
            length_unit: 0.1,
            solver_iterations: 16,
            internal_iterations: 1,
            contact_frequency: 480.0,
            contact_damping_ratio: 5.0,
            grip_force: 70.0,
            closing_speed: 0.1,
            hold_stiffness: 20000.0,
            closing_damping: 100.0,
            close_time: 0.5,
            density: 150.0,
            friction: 0.5,
            finger_mass: 0.05,
            gravity: GravityMode::default(),
            hold_time: 0.1,
            shake_linear_accel: 10.0,
            shake_linear_time: 0.3,
            shake_angular_accel: 40.0,
            shake_angular_time: 0.3,
            max_slip: 0.03,
            lost_distance: 0.15,
            record_every: 4,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    pub stage: Stage,
    /// With [`Stage::Both`], whether a grasp must also pass the analytic friction test
    /// to go on to physics (false: only collision and contact tests gate it). Default false.
    pub physics_needs_friction: bool,
    pub gripper: Gripper,
    pub analytic: AnalyticConfig,
    pub physics: PhysicsConfig,
    /// Seed of the quality perturbations; outcomes are a pure function of
    /// (object, grasp, config, seed), whatever the thread count.
    pub seed: u64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            stage: Stage::Both,
            physics_needs_friction: false,
            gripper: Gripper::franka_panda(),
            analytic: AnalyticConfig::default(),
            physics: PhysicsConfig::default(),
            seed: 0,
        }
    }
}

impl EvalConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        let a = &self.analytic;
        let p = &self.physics;
        let bad = |m: &str| Err(SimError::InvalidConfig(m.to_string()));
        if a.ray_grid.iter().any(|&n| n == 0 || n > 64) {
            return bad("analytic.ray_grid entries must be in 1..=64");
        }
        if !(a.contact_tolerance >= 0.0 && a.contact_tolerance < 0.05) {
            return bad("analytic.contact_tolerance must be in [0, 0.05) m");
        }
        if !(a.friction > 0.0 && a.friction.is_finite()) {
            return bad("analytic.friction must be positive");
        }
        if a.mu_sweep.iter().any(|m| !(*m > 0.0 && m.is_finite()))
            || a.mu_sweep.windows(2).any(|w| w[0] >= w[1])
        {
            return bad("analytic.mu_sweep must be positive and strictly ascending");
        }
        if !a.collision_margin.is_finite() || a.collision_margin.abs() > 0.02 {
            return bad("analytic.collision_margin must be within +-0.02 m");
        }
        if !(a.min_pad_clearance >= 0.0 && a.min_pad_clearance < 0.02) {
            return bad("analytic.min_pad_clearance must be in [0, 0.02) m");
        }
        if !(a.filled_opening_min_patch >= 0.0 && a.filled_opening_min_patch.is_finite()) {
            return bad("analytic.filled_opening_min_patch must be a fraction >= 0");
        }
        if !(a.filled_opening_max_offset >= 0.0 && a.filled_opening_max_offset.is_finite()) {
            return bad("analytic.filled_opening_max_offset must be >= 0 m");
        }
        if !(a.grazing_angle_deg > 0.0 && a.grazing_angle_deg.is_finite()) {
            return bad("analytic.grazing_angle_deg must be positive");
        }
        if !(a.min_pressable_fraction >= 0.0 && a.min_pressable_fraction.is_finite()) {
            return bad("analytic.min_pressable_fraction must be a fraction >= 0");
        }
        if !(a.settle_min_fraction >= 0.0 && a.settle_min_fraction.is_finite()) {
            return bad("analytic.settle_min_fraction must be a fraction >= 0");
        }
        if a.quality_samples > 256 {
            return bad("analytic.quality_samples must be at most 256");
        }
        let positive = [
            ("physics.dt", p.dt),
            ("physics.length_unit", p.length_unit),
            ("physics.contact_frequency", p.contact_frequency),
            ("physics.contact_damping_ratio", p.contact_damping_ratio),
            ("physics.grip_force", p.grip_force),
            ("physics.closing_speed", p.closing_speed),
            ("physics.hold_stiffness", p.hold_stiffness),
            ("physics.close_time", p.close_time),
            ("physics.density", p.density),
            ("physics.finger_mass", p.finger_mass),
            ("physics.max_slip", p.max_slip),
            ("physics.lost_distance", p.lost_distance),
            ("physics.vhacd_voxel_size", p.vhacd_voxel_size),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(SimError::InvalidConfig(format!(
                    "{name} must be positive, got {v}"
                )));
            }
        }
        let non_negative = [
            ("physics.friction", p.friction),
            ("physics.hold_time", p.hold_time),
            ("physics.closing_damping", p.closing_damping),
            ("physics.shake_linear_accel", p.shake_linear_accel),
            ("physics.shake_linear_time", p.shake_linear_time),
            ("physics.shake_angular_accel", p.shake_angular_accel),
            ("physics.shake_angular_time", p.shake_angular_time),
        ];
        for (name, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(SimError::InvalidConfig(format!(
                    "{name} must be >= 0, got {v}"
                )));
            }
        }
        if p.dt > 0.02 {
            return bad("physics.dt must be at most 0.02 s");
        }
        if p.solver_iterations == 0 || p.solver_iterations > 64 {
            return bad("physics.solver_iterations must be in 1..=64");
        }
        if p.internal_iterations == 0 || p.internal_iterations > 64 {
            return bad("physics.internal_iterations must be in 1..=64");
        }
        let total = p.close_time + p.hold_time + p.shake_linear_time + p.shake_angular_time;
        if total / p.dt > 1e5 {
            return bad("the protocol is longer than 100,000 steps");
        }
        if let GravityMode::AfterClosing { vector } = p.gravity
            && vector.iter().any(|v| !v.is_finite())
        {
            return bad("physics.gravity.vector must be finite");
        }
        if p.record_every == 0 {
            return bad("physics.record_every must be at least 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_json_is_the_default_and_typos_are_rejected() {
        let c: EvalConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c, EvalConfig::default());
        c.validate().unwrap();
        assert!(serde_json::from_str::<EvalConfig>(r#"{"physics":{"grip_forse":3}}"#).is_err());
        let mut bad = EvalConfig::default();
        bad.physics.dt = 0.0;
        assert!(bad.validate().is_err());
        let g: EvalConfig =
            serde_json::from_str(r#"{"physics":{"gravity":{"mode":"off"}}}"#).unwrap();
        assert_eq!(g.physics.gravity, GravityMode::Off);
    }
}
