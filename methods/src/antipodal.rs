//! `antipodal`: a non-learning geometric sampler in the spirit of GPD.
//!
//! 1. Surface: the mesh when the object is a closed mesh (exact opposite contacts by ray
//!    casting), else the cloud with its normals, or with normals estimated by PCA over
//!    the 16 nearest neighbours and oriented away from the centroid.
//! 2. Antipodal pairs (the dataset crate's candidate generator) fix the closing axis and
//!    the point between the pads. A cloud (a single view, usually) rarely shows both
//!    sides of the object, so clouds also get GPD's own candidates, which need no
//!    observed partner: the closing axis is the normal at a random point, the pads'
//!    centre is pushed inward from it, and the point lands at a random pad depth.
//! 3. Hand search: the roll about the closing axis is drawn only among rolls whose
//!    approach lies in the cone (pairs whose closing axis is too close to the cone axis
//!    have none and are skipped), so every returned grasp is in the cone.
//! 4. Collision and closing checks. Meshes: the simulator's analytic stage; colliding
//!    hands and hands closing on nothing are dropped, the score is its robust friction
//!    margin. Clouds: no point inside the palm or the open fingers and enough points
//!    between the pads; the score is how much of the object lies between the pads,
//!    1 - exp(-points / 16).

use std::time::Instant;

use capgrasp_dataset::antipodal::{AntipodalConfig, CloudSurface, Surface, antipodal_grasps_with};
use capgrasp_dataset::{Mesh, ObjectMesh as SolidSurface};
use capgrasp_models::gripper::BoxShape;
use capgrasp_models::sampler::{SampleOutput, ScoredGrasp};
use capgrasp_models::task::{Subtask, Task};
use capgrasp_models::{Cone, Grasp, Gripper};
use capgrasp_sim::{EvalConfig, Stage, Verdict};
use nalgebra::{Matrix3, Point3, Rotation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::method::{Method, MethodError, ObjectInput, SampleRequest, TriangleMesh};

/// Clouds are reduced to this many points (FPS) before the O(n^2) steps.
const MAX_POINTS: usize = 2048;
const NORMAL_NEIGHBOURS: usize = 16;
/// Fewer points than this between the pads is "closing on nothing".
const MIN_POINTS_BETWEEN_PADS: usize = 3;
/// Rolls tried per antipodal pair.
const ROLLS_PER_PAIR: usize = 3;
/// Candidate rounds before returning what was found.
const MAX_ROUNDS: usize = 12;
/// In-cone candidates gathered per requested grasp before the collision checks.
const CANDIDATES_PER_GRASP: usize = 3;

pub struct Antipodal {
    gripper: Gripper,
    config: AntipodalConfig,
}

impl Default for Antipodal {
    fn default() -> Self {
        Self {
            gripper: Gripper::franka_panda(),
            config: AntipodalConfig::default(),
        }
    }
}

impl Method for Antipodal {
    fn name(&self) -> &'static str {
        "antipodal"
    }

    fn summary(&self) -> &'static str {
        "geometric antipodal sampler with hand search inside the cone (GPD style, no learning)"
    }

    fn sample(
        &self,
        object: &ObjectInput,
        request: &SampleRequest,
        task: &dyn Task,
    ) -> Result<SampleOutput, MethodError> {
        let start = Instant::now();
        request.validate(object)?;
        task.checkpoint(0.0, "preparing the surface")?;
        let keep = capgrasp_scan::farthest_point_sample(&object.cloud, MAX_POINTS, request.seed);
        let cloud: Vec<Point3<f32>> = keep.iter().map(|&i| object.cloud[i]).collect();
        let solid = object.mesh.as_ref().and_then(solid_surface);
        // Normals of the cloud, when the cloud (not a closed mesh) is the surface.
        let mut cloud_normals: Option<Vec<Vector3<f32>>> = None;
        let surface: Box<dyn Surface> = match solid {
            Some(solid) => Box::new(solid),
            None => {
                let normals: Vec<Vector3<f32>> = match &object.normals {
                    Some(n) => keep.iter().map(|&i| n[i]).collect(),
                    None => estimate_normals(&cloud, NORMAL_NEIGHBOURS),
                };
                cloud_normals = Some(normals.clone());
                Box::new(CloudSurface::new(cloud.clone(), normals).map_err(MethodError::BadInput)?)
            }
        };
        let mut rng = ChaCha8Rng::seed_from_u64(request.seed);
        let wanted = CANDIDATES_PER_GRASP * request.n;
        let mut candidates: Vec<Grasp> = Vec::new();
        for round in 0..MAX_ROUNDS {
            task.checkpoint(
                0.5 * round as f64 / MAX_ROUNDS as f64,
                &format!("hand search: {} of {wanted} candidates", candidates.len()),
            )?;
            let pairs = antipodal_grasps_with(
                surface.as_ref(),
                &self.gripper,
                request.n.max(32),
                rng.random(),
                &self.config,
            );
            if let Some(normals) = &cloud_normals {
                candidates.extend(normal_axis_candidates(
                    &cloud,
                    normals,
                    &self.gripper,
                    &request.cone,
                    request.n.max(32),
                    &mut rng,
                ));
            } else if pairs.is_empty() {
                break;
            }
            for pair in pairs {
                let centre = nalgebra::center(&pair.contacts[0], &pair.contacts[1]);
                let depth =
                    (centre - Point3::from(pair.grasp.position)).dot(&pair.grasp.approach());
                let axis = pair.grasp.closing_axis();
                for _ in 0..ROLLS_PER_PAIR {
                    match roll_into_cone(&axis, &centre, depth, &request.cone, &mut rng) {
                        Some(g) => candidates.push(g),
                        None => break,
                    }
                }
            }
            if candidates.len() >= wanted {
                break;
            }
        }
        let checks = Subtask::new(task, 0.5, 0.95);
        let mut found = match &object.mesh {
            Some(mesh) => self.check_on_mesh(mesh, &candidates, request, &checks)?,
            None => check_on_cloud(
                &CloudHand::new(&self.gripper),
                &cloud,
                &candidates,
                &request.cone,
            ),
        };
        found.sort_by(|a, b| b.score.total_cmp(&a.score));
        found.truncate(request.n);
        task.checkpoint(1.0, &format!("{} grasps", found.len()))?;
        let kept_ratio = if found.is_empty() {
            0.0
        } else {
            found.iter().filter(|g| g.in_cone).count() as f64 / found.len() as f64
        };
        Ok(SampleOutput {
            grasps: found,
            kept_ratio,
            elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }
}

impl Antipodal {
    /// The simulator's analytic stage: drop colliding hands and hands closing on
    /// nothing, score by the robust friction margin.
    fn check_on_mesh(
        &self,
        mesh: &TriangleMesh,
        candidates: &[Grasp],
        request: &SampleRequest,
        task: &dyn Task,
    ) -> Result<Vec<ScoredGrasp>, MethodError> {
        let vertices = mesh.vertices.iter().map(|p| p.cast::<f64>()).collect();
        let object =
            capgrasp_sim::ObjectMesh::new(vertices, mesh.triangles.clone()).map_err(|e| {
                MethodError::BadInput(format!("the object mesh cannot be simulated: {e}"))
            })?;
        let config = EvalConfig {
            stage: Stage::Analytic,
            seed: request.seed,
            ..EvalConfig::default()
        };
        let outcomes = capgrasp_sim::evaluate(&object, candidates, &config, task)?;
        Ok(candidates
            .iter()
            .zip(outcomes)
            .filter(|(_, o)| {
                !matches!(
                    o.verdict,
                    Verdict::Collision | Verdict::Empty | Verdict::Invalid
                )
            })
            .map(|(g, o)| scored(*g, o.quality as f32, &request.cone))
            .collect())
    }
}

/// The mesh as a solid for exact opposite contacts; `None` when it is not closed.
fn solid_surface(mesh: &TriangleMesh) -> Option<SolidSurface> {
    let m = Mesh::new(mesh.vertices.clone(), mesh.triangles.clone()).ok()?;
    m.check_closed_oriented().ok()?;
    SolidSurface::from_parts(vec![m]).ok()
}

fn check_on_cloud(
    hand: &CloudHand,
    cloud: &[Point3<f32>],
    candidates: &[Grasp],
    cone: &Cone,
) -> Vec<ScoredGrasp> {
    candidates
        .iter()
        .filter_map(|g| {
            let between = hand.check(g, cloud)?;
            Some(scored(
                *g,
                (1.0 - (-(between as f64) / 16.0).exp()) as f32,
                cone,
            ))
        })
        .collect()
}

fn scored(grasp: Grasp, score: f32, cone: &Cone) -> ScoredGrasp {
    ScoredGrasp {
        grasp,
        score,
        discriminator: None,
        feasibility: None,
        in_cone: cone.contains(&grasp.approach()),
        cone_angle_deg: cone.angle_to(&grasp.approach()).to_degrees(),
    }
}

/// A gripper pose closing along `axis` on `centre` (at `depth` along the approach from
/// the hand base) whose approach lies in `cone`, with the roll drawn uniformly among
/// the feasible ones. `None` when no roll reaches the cone.
fn roll_into_cone(
    axis: &Unit<Vector3<f64>>,
    centre: &Point3<f64>,
    depth: f64,
    cone: &Cone,
    rng: &mut ChaCha8Rng,
) -> Option<Grasp> {
    let a = cone.axis().into_inner();
    let x = axis.into_inner();
    // Approaches are perpendicular to the closing axis: z = z0 rotated by phi about x,
    // where z0 is the cone axis projected on that plane; then z . a = |proj| cos(phi).
    let proj = a - x * x.dot(&a);
    let len = proj.norm();
    let cos_alpha = cone.half_angle().cos();
    let (z0, phi_max) = if len < 1e-9 {
        if cos_alpha > 0.0 {
            return None;
        }
        (any_perpendicular(&x), std::f64::consts::PI)
    } else if cos_alpha <= -len {
        (proj / len, std::f64::consts::PI)
    } else if cos_alpha > len {
        return None;
    } else {
        (proj / len, (cos_alpha / len).clamp(-1.0, 1.0).acos())
    };
    let phi = rng.random_range(-phi_max..=phi_max);
    let z = Rotation3::from_axis_angle(axis, phi) * z0;
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    let grasp = Grasp::new(
        UnitQuaternion::from_rotation_matrix(&r),
        centre.coords - z * depth,
    );
    cone.contains(&grasp.approach()).then_some(grasp)
}

/// GPD's candidates on a cloud: closing along the normal at a random point, the pads'
/// centre 5 mm to 90% of half the opening inside the surface (so the far side of an
/// object up to most of the opening thick lies between the pads), the point at a random
/// depth between the pads. Candidates whose normal admits no roll into the cone are
/// skipped; the caller's cloud check rejects the colliding ones.
fn normal_axis_candidates(
    cloud: &[Point3<f32>],
    normals: &[Vector3<f32>],
    gripper: &Gripper,
    cone: &Cone,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<Grasp> {
    let f = &gripper.finger;
    let max_inset = (0.45 * gripper.max_opening).max(0.006);
    let mut out = Vec::with_capacity(count);
    if cloud.is_empty() {
        return out;
    }
    for _ in 0..count {
        let i = rng.random_range(0..cloud.len());
        let n = normals[i].cast::<f64>();
        let Some(axis) = Unit::try_new(n, 1e-6) else {
            continue;
        };
        let inset = rng.random_range(0.005..max_inset);
        let centre = cloud[i].cast::<f64>() - axis.into_inner() * inset;
        let depth = rng.random_range(f.pad_z_min..=f.pad_z_max);
        if let Some(g) = roll_into_cone(&axis, &centre, depth, cone, rng) {
            out.push(g);
        }
    }
    out
}

fn any_perpendicular(x: &Vector3<f64>) -> Vector3<f64> {
    let helper = if x.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    x.cross(&helper).normalize()
}

/// The open hand as boxes in the gripper frame, checked against cloud points.
struct CloudHand {
    solid: [BoxShape; 3],
    closing: BoxShape,
}

impl CloudHand {
    fn new(g: &Gripper) -> Self {
        let f = &g.finger;
        let closing = BoxShape {
            center: [0.0, 0.0, (f.pad_z_min + f.pad_z_max) / 2.0],
            half_extents: [
                g.max_opening / 2.0,
                f.half_width,
                (f.pad_z_max - f.pad_z_min) / 2.0,
            ],
        };
        Self {
            solid: [
                g.palm,
                g.finger_box(1.0, g.max_opening),
                g.finger_box(-1.0, g.max_opening),
            ],
            closing,
        }
    }

    /// Points between the pads, or `None` when a point is inside the hand or too few
    /// points are between the pads.
    fn check(&self, grasp: &Grasp, cloud: &[Point3<f32>]) -> Option<usize> {
        let inv = grasp.isometry().inverse();
        let mut between = 0;
        for p in cloud {
            let local = inv * p.cast::<f64>();
            if self.solid.iter().any(|b| inside(b, &local)) {
                return None;
            }
            between += inside(&self.closing, &local) as usize;
        }
        (between >= MIN_POINTS_BETWEEN_PADS).then_some(between)
    }
}

fn inside(b: &BoxShape, p: &Point3<f64>) -> bool {
    (0..3).all(|i| (p[i] - b.center[i]).abs() <= b.half_extents[i])
}

/// Unit normals by PCA over the `k` nearest neighbours, pointing away from the
/// centroid. O(n^2): callers reduce large clouds first.
pub fn estimate_normals(cloud: &[Point3<f32>], k: usize) -> Vec<Vector3<f32>> {
    let centroid = cloud
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.coords.cast::<f64>())
        / cloud.len().max(1) as f64;
    let k = k.min(cloud.len());
    let mut dist: Vec<(f32, usize)> = Vec::with_capacity(cloud.len());
    cloud
        .iter()
        .map(|p| {
            dist.clear();
            dist.extend(
                cloud
                    .iter()
                    .enumerate()
                    .map(|(j, q)| ((q - p).norm_squared(), j)),
            );
            let kth = k.saturating_sub(1);
            dist.select_nth_unstable_by(kth, |a, b| a.0.total_cmp(&b.0));
            let nbrs = &dist[..k];
            let mean = nbrs.iter().fold(Vector3::zeros(), |acc, &(_, j)| {
                acc + cloud[j].coords.cast::<f64>()
            }) / k as f64;
            let mut cov = Matrix3::zeros();
            for &(_, j) in nbrs {
                let d = cloud[j].coords.cast::<f64>() - mean;
                cov += d * d.transpose();
            }
            let eig = cov.symmetric_eigen();
            let (imin, _) =
                eig.eigenvalues
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |best, (i, &v)| if v < best.1 { (i, v) } else { best },
                    );
            let mut n: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
            if n.dot(&(p.coords.cast::<f64>() - centroid)) < 0.0 {
                n = -n;
            }
            n.cast::<f32>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use capgrasp_models::task::Silent;

    /// Points on the surface of a 4 x 4 x 6 cm box centred at the origin.
    fn box_cloud() -> Vec<Point3<f32>> {
        let (hx, hy, hz) = (0.02f32, 0.02f32, 0.03f32);
        let mut pts = Vec::new();
        let steps = 12;
        for i in 0..=steps {
            for j in 0..=steps {
                let u = i as f32 / steps as f32 * 2.0 - 1.0;
                let v = j as f32 / steps as f32 * 2.0 - 1.0;
                for s in [-1.0f32, 1.0] {
                    pts.push(Point3::new(s * hx, u * hy, v * hz));
                    pts.push(Point3::new(u * hx, s * hy, v * hz));
                    pts.push(Point3::new(u * hx, v * hy, s * hz));
                }
            }
        }
        pts
    }

    #[test]
    fn normals_point_outward_on_a_box_face() {
        let cloud = box_cloud();
        let n = estimate_normals(&cloud, 16);
        // A point in the middle of the +x face.
        let i = cloud
            .iter()
            .position(|p| p.x == 0.02 && p.y.abs() < 1e-6 && p.z.abs() < 1e-6)
            .unwrap();
        assert!(n[i].x > 0.95, "{:?}", n[i]);
    }

    /// A single view of the box sees no opposite faces, so antipodal pairs cannot form;
    /// the normal-axis candidates still find grasps, all in the cone and clear of the
    /// seen points.
    #[test]
    fn a_one_sided_view_still_gets_grasps() {
        // What a camera at (+1, +1, +1) sees: the +x, +y and +z faces.
        let seen: Vec<Point3<f32>> = box_cloud()
            .into_iter()
            .filter(|p| {
                (p.x - 0.02).abs() < 1e-6 || (p.y - 0.02).abs() < 1e-6 || (p.z - 0.03).abs() < 1e-6
            })
            .collect();
        let cone = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 45.0).unwrap();
        let object = ObjectInput {
            cloud: seen.clone(),
            ..Default::default()
        };
        let out = Antipodal::default()
            .sample(
                &object,
                &SampleRequest {
                    cone,
                    n: 20,
                    seed: 3,
                },
                &Silent,
            )
            .unwrap();
        assert!(out.grasps.len() >= 10, "{} grasps", out.grasps.len());
        let hand = CloudHand::new(&Gripper::franka_panda());
        for g in &out.grasps {
            assert!(cone.contains(&g.grasp.approach()));
            assert!(hand.check(&g.grasp, &seen).is_some());
        }
    }

    #[test]
    fn grasps_are_in_the_cone_and_collision_free() {
        let cone = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 30.0).unwrap();
        let object = ObjectInput {
            cloud: box_cloud(),
            ..Default::default()
        };
        let out = Antipodal::default()
            .sample(
                &object,
                &SampleRequest {
                    cone,
                    n: 20,
                    seed: 1,
                },
                &Silent,
            )
            .unwrap();
        assert!(!out.grasps.is_empty());
        assert_eq!(out.kept_ratio, 1.0);
        let hand = CloudHand::new(&Gripper::franka_panda());
        for g in &out.grasps {
            assert!(cone.contains(&g.grasp.approach()));
            assert!(hand.check(&g.grasp, &object.cloud).is_some());
            assert!(g.score > 0.0);
        }
        let again = Antipodal::default()
            .sample(
                &object,
                &SampleRequest {
                    cone,
                    n: 20,
                    seed: 1,
                },
                &Silent,
            )
            .unwrap();
        assert_eq!(again.grasps.len(), out.grasps.len());
        assert!(
            again
                .grasps
                .iter()
                .zip(&out.grasps)
                .all(|(a, b)| a.grasp == b.grasp)
        );
    }

    /// A closed 4 x 4 x 6 cm box mesh (outward-facing triangles).
    fn box_mesh() -> TriangleMesh {
        let (hx, hy, hz) = (0.02f32, 0.02f32, 0.03f32);
        let vertices = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { -hx } else { hx },
                    if i & 2 == 0 { -hy } else { hy },
                    if i & 4 == 0 { -hz } else { hz },
                )
            })
            .collect();
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        TriangleMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn mesh_objects_are_checked_by_the_simulator() {
        let cone = Cone::from_degrees(Vector3::new(0.0, 0.0, -1.0), 45.0).unwrap();
        let mesh = box_mesh();
        let (cloud, normals) =
            capgrasp_scan::sample_surface(&mesh.vertices, &mesh.triangles, 1024, 5);
        let object = ObjectInput {
            cloud,
            normals: Some(normals),
            mesh: Some(mesh.clone()),
        };
        let out = Antipodal::default()
            .sample(
                &object,
                &SampleRequest {
                    cone,
                    n: 10,
                    seed: 2,
                },
                &Silent,
            )
            .unwrap();
        assert!(!out.grasps.is_empty());
        let sim_mesh = capgrasp_sim::ObjectMesh::new(
            mesh.vertices.iter().map(|p| p.cast()).collect(),
            mesh.triangles,
        )
        .unwrap();
        let grasps: Vec<Grasp> = out.grasps.iter().map(|g| g.grasp).collect();
        let config = EvalConfig {
            stage: Stage::Analytic,
            ..EvalConfig::default()
        };
        for (g, o) in out
            .grasps
            .iter()
            .zip(capgrasp_sim::evaluate(&sim_mesh, &grasps, &config, &Silent).unwrap())
        {
            assert!(cone.contains(&g.grasp.approach()));
            assert!(!o.collided(), "{o:?}");
        }
    }

    #[test]
    fn narrow_cone_results_respect_it() {
        let cone = Cone::from_degrees(Vector3::x(), 2.0).unwrap();
        let object = ObjectInput {
            cloud: box_cloud(),
            ..Default::default()
        };
        let out = Antipodal::default()
            .sample(
                &object,
                &SampleRequest {
                    cone,
                    n: 10,
                    seed: 3,
                },
                &Silent,
            )
            .unwrap();
        assert!(
            out.grasps
                .iter()
                .all(|g| cone.contains(&g.grasp.approach()))
        );
    }

    #[test]
    fn roll_search_respects_the_cone() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let cone = Cone::from_degrees(Vector3::new(0.3, -1.0, 0.2), 20.0).unwrap();
        for i in 0..200 {
            let t = i as f64 * 0.1;
            let axis = Unit::new_normalize(Vector3::new(t.cos(), 0.3 * t.sin(), t.sin()));
            if let Some(g) = roll_into_cone(&axis, &Point3::origin(), 0.1, &cone, &mut rng) {
                assert!(cone.contains(&g.approach()));
                assert!((g.closing_axis().into_inner() - axis.into_inner()).norm() < 1e-9);
                // The centre stays at depth 0.1 along the approach.
                assert!(
                    (Point3::from(g.position) + g.approach().into_inner() * 0.1 - Point3::origin())
                        .norm()
                        < 1e-9
                );
            }
        }
    }
}
