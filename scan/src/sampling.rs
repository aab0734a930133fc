//! Turning scans into fixed-size point clouds: area-weighted surface sampling of meshes
//! and farthest point sampling (FPS). Both are deterministic for a seed.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Farthest point sampling: indices of `n` points of `points`, each the farthest from
/// those chosen before it. The first index is drawn from `seed`. Returns all indices
/// (in order) when `n >= points.len()`. O(n * len).
pub fn farthest_point_sample(points: &[Point3<f32>], n: usize, seed: u64) -> Vec<usize> {
    let len = points.len();
    if n >= len {
        return (0..len).collect();
    }
    if n == 0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut chosen = Vec::with_capacity(n);
    let mut dist = vec![f32::INFINITY; len];
    let mut current = rng.random_range(0..len);
    for _ in 0..n {
        chosen.push(current);
        let c = points[current];
        let mut best = (0usize, -1.0f32);
        for (i, (p, d)) in points.iter().zip(dist.iter_mut()).enumerate() {
            let dd = (p - c).norm_squared();
            if dd < *d {
                *d = dd;
            }
            if *d > best.1 {
                best = (i, *d);
            }
        }
        current = best.0;
    }
    chosen
}

/// `n` points drawn uniformly over the surface of a triangle mesh (each triangle chosen
/// with probability proportional to its area), with the face normal of each.
/// Degenerate triangles are never chosen. Empty when the mesh has no area.
pub fn sample_surface(
    vertices: &[Point3<f32>],
    triangles: &[[u32; 3]],
    n: usize,
    seed: u64,
) -> (Vec<Point3<f32>>, Vec<Vector3<f32>>) {
    let mut cumulative = Vec::with_capacity(triangles.len());
    let mut total = 0.0f64;
    for t in triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize].coords.cast::<f64>());
        total += 0.5 * (b - a).cross(&(c - a)).norm();
        cumulative.push(total);
    }
    if total.is_nan() || total <= 0.0 || n == 0 {
        return (Vec::new(), Vec::new());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    for _ in 0..n {
        let r = rng.random::<f64>() * total;
        let k = cumulative
            .partition_point(|&c| c <= r)
            .min(triangles.len() - 1);
        let [a, b, c] = triangles[k].map(|i| vertices[i as usize].coords.cast::<f64>());
        // Uniform barycentric coordinates by reflecting the unit square's upper half.
        let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        let p = a + (b - a) * u + (c - a) * v;
        let nrm = (b - a).cross(&(c - a));
        points.push(Point3::from(p.cast::<f32>()));
        normals.push(nrm.normalize().cast::<f32>());
    }
    (points, normals)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fps_spreads_points_and_is_deterministic() {
        let pts: Vec<Point3<f32>> = (0..100).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        let a = farthest_point_sample(&pts, 3, 7);
        assert_eq!(a, farthest_point_sample(&pts, 3, 7));
        // The second pick is the end of the segment farthest from the (random) first.
        let far_end = if a[0] < 50 { 99 } else { 0 };
        assert_eq!(a[1], far_end, "{a:?}");
        // Every pick is the point farthest from those before it.
        let ten = farthest_point_sample(&pts, 10, 3);
        for k in 1..ten.len() {
            let gap = |i: usize| ten[..k].iter().map(|&j| i.abs_diff(j)).min().unwrap();
            assert_eq!(gap(ten[k]), (0..100).map(gap).max().unwrap(), "{ten:?}");
        }
        assert_eq!(farthest_point_sample(&pts, 500, 1).len(), 100);
    }

    #[test]
    fn surface_samples_lie_on_the_triangle() {
        let v = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        let (p, n) = sample_surface(&v, &[[0, 1, 2], [0, 0, 1]], 200, 3);
        assert_eq!(p.len(), 200);
        assert!(
            p.iter()
                .all(|q| q.z == 0.0 && q.x >= 0.0 && q.y >= 0.0 && q.x + q.y <= 1.0 + 1e-6)
        );
        assert!(n.iter().all(|m| (m.z - 1.0).abs() < 1e-6));
    }
}
