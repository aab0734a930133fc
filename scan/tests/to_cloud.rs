//! Mesh-to-cloud conversion: area-weighted surface samples thinned by FPS.

use std::path::Path;

use capgrasp_scan::{DEFAULT_CLOUD_POINTS, ReadOptions, Scan, read_path};
use nalgebra::Point3;

fn unit_cube() -> Scan {
    let v: Vec<Point3<f32>> = (0..8)
        .map(|i| {
            Point3::new(
                (i & 1) as f32 - 0.5,
                ((i >> 1) & 1) as f32 - 0.5,
                ((i >> 2) & 1) as f32 - 0.5,
            )
        })
        .collect();
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Scan::mesh(v, triangles)
}

#[test]
fn mesh_samples_lie_on_the_surface_and_cover_every_face() {
    let cloud = unit_cube().to_cloud(DEFAULT_CLOUD_POINTS, 42);
    assert_eq!(cloud.points.len(), 1024);
    assert!(!cloud.is_mesh());
    let normals = cloud.normals.as_ref().unwrap();
    let mut per_face = [0usize; 6];
    for (p, n) in cloud.points.iter().zip(normals) {
        let on_face = p
            .coords
            .iter()
            .filter(|c| (c.abs() - 0.5).abs() < 1e-5)
            .count();
        assert!(
            on_face >= 1 && p.coords.amax() <= 0.5 + 1e-5,
            "{p} is not on the cube"
        );
        assert!((n.norm() - 1.0).abs() < 1e-5);
        let axis = n.iamax();
        per_face[axis * 2 + usize::from(n[axis] > 0.0)] += 1;
    }
    // Six equal faces: FPS spreads points evenly, so each gets about a sixth.
    assert!(
        per_face.iter().all(|&k| (120..220).contains(&k)),
        "{per_face:?}"
    );
}

#[test]
fn conversion_is_deterministic_for_a_seed() {
    let mesh = unit_cube();
    assert_eq!(mesh.to_cloud(256, 5), mesh.to_cloud(256, 5));
    assert_ne!(mesh.to_cloud(256, 5).points, mesh.to_cloud(256, 6).points);
}

#[test]
fn fps_spreads_samples_better_than_the_first_n_samples() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/objects/random/003.obj"
    ));
    let mesh = read_path(path, &ReadOptions::with_scale(0.015)).unwrap();
    let cloud = mesh.to_cloud(256, 1);
    let (lo, hi) = mesh.bbox();
    for p in &cloud.points {
        assert!(p.x >= lo.x - 1e-6 && p.y >= lo.y - 1e-6 && p.z >= lo.z - 1e-6);
        assert!(p.x <= hi.x + 1e-6 && p.y <= hi.y + 1e-6 && p.z <= hi.z + 1e-6);
    }
    // Coverage: the largest distance from a dense sample to its nearest chosen point.
    let dense = mesh.to_cloud(4096, 9).points;
    let coverage = |chosen: &[Point3<f32>]| {
        dense
            .iter()
            .map(|d| {
                chosen
                    .iter()
                    .map(|c| (c - d).norm())
                    .fold(f32::INFINITY, f32::min)
            })
            .fold(0.0f32, f32::max)
    };
    let (random_like, _) = capgrasp_scan::sample_surface(&mesh.points, &mesh.triangles, 256, 1);
    assert!(
        coverage(&cloud.points) < coverage(&random_like),
        "FPS should cover the surface better"
    );
}

#[test]
fn clouds_are_thinned_by_fps_or_kept_whole() {
    let pts: Vec<Point3<f32>> = (0..2000)
        .map(|i| Point3::new((i % 40) as f32, (i / 40) as f32, 0.0))
        .collect();
    let mut cloud = Scan::cloud(pts.clone(), None);
    cloud.colors = Some(vec![[1, 2, 3]; pts.len()]);
    let thin = cloud.to_cloud(100, 3);
    assert_eq!(thin.points.len(), 100);
    assert_eq!(thin.colors.as_ref().unwrap().len(), 100);
    assert!(thin.points.iter().all(|p| pts.contains(p)));
    let whole = cloud.to_cloud(5000, 3);
    assert_eq!(whole.points, pts);
}
