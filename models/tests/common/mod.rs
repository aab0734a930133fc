//! Shared fixtures: a box-shaped cloud, top-down grasps on it, tiny network configs.
#![allow(dead_code)]

use capgrasp_models::nets::{
    CvaeConfig, DiscriminatorConfig, PointNet2Config, SetAbstractionConfig,
};
use capgrasp_models::{Grasp, TrainingObject, TrainingSet, View};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};

pub fn tiny_backbone() -> PointNet2Config {
    PointNet2Config {
        num_points: 128,
        levels: vec![
            SetAbstractionConfig {
                npoint: 32,
                radius: 0.04,
                nsample: 8,
                mlp: vec![16, 16],
            },
            SetAbstractionConfig {
                npoint: 8,
                radius: 0.08,
                nsample: 8,
                mlp: vec![16, 32],
            },
        ],
        global_mlp: vec![32, 32],
        fc: vec![32],
        global_scale: 0.1,
    }
}

pub fn tiny_cvae() -> CvaeConfig {
    CvaeConfig {
        backbone: tiny_backbone(),
        latent: 4,
        condition: Default::default(),
    }
}

pub fn tiny_discriminator() -> DiscriminatorConfig {
    DiscriminatorConfig {
        backbone: tiny_backbone(),
    }
}

/// Points on the surface of a 6 x 4 x 8 cm box centred at `centre`.
pub fn box_cloud(centre: Vector3<f32>, n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let h = Vector3::new(0.03f32, 0.02, 0.04);
    (0..n)
        .map(|_| {
            let mut p = Vector3::new(
                rng.random_range(-h.x..h.x),
                rng.random_range(-h.y..h.y),
                rng.random_range(-h.z..h.z),
            );
            let axis = rng.random_range(0..3);
            p[axis] = if rng.random::<bool>() {
                h[axis]
            } else {
                -h[axis]
            };
            Point3::from(p + centre)
        })
        .collect()
}

/// A grasp approaching along `approach` whose finger centre is at `centre`, rolled by `roll`.
pub fn grasp_towards(approach: Vector3<f64>, centre: Vector3<f64>, roll: f64) -> Grasp {
    let a = approach.normalize();
    let r = UnitQuaternion::rotation_between(&Vector3::z(), &a).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let rot = r * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    let c_local = capgrasp_models::refine::grasp_centre_local();
    Grasp::new(rot, centre - rot * c_local)
}

/// A one-view training object: the box with top-down successes and sideways failures.
pub fn box_object(name: &str, seed: u64) -> TrainingObject {
    let cloud = box_cloud(Vector3::new(0.0, 0.0, 0.0), 300, seed);
    let mut grasps = Vec::new();
    let mut success = Vec::new();
    for i in 0..8 {
        let roll = i as f64 * 0.4;
        grasps.push(grasp_towards(
            -Vector3::z(),
            Vector3::new(0.0, 0.0, 0.03),
            roll,
        ));
        success.push(true);
        grasps.push(grasp_towards(
            Vector3::new(1.0, 0.0, 0.2),
            Vector3::new(0.08, 0.0, 0.0),
            roll,
        ));
        success.push(false);
    }
    TrainingObject {
        name: name.into(),
        views: vec![View {
            cloud,
            camera_from_object: Isometry3::identity(),
        }],
        grasps,
        success,
        hard_negatives: Vec::new(),
    }
}

pub fn box_set(objects: usize) -> TrainingSet {
    TrainingSet {
        objects: (0..objects)
            .map(|i| box_object(&format!("box{i}"), i as u64))
            .collect(),
        recipe: serde_json::json!({"generator": "tests/common box_set"}),
    }
}
