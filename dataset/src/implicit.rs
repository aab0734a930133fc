//! Closed meshes of implicit solids `{p : f(p) > 0}` by marching tetrahedra.
//!
//! Marching tetrahedra (rather than cubes) because the piecewise-linear level set of a
//! field sampled on a tetrahedral grid is always a closed 2-manifold once no sample is
//! exactly zero: no ambiguous cases, no holes, so every output passes
//! [`Mesh::check_closed_oriented`] without repair. The field is forced negative on the
//! grid's boundary, which closes shapes that would leave the box.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};

use crate::mesh::Mesh;

/// The six tetrahedra of a cube around its main diagonal (corner 0 to corner 7; corner
/// bit 1 = +x, 2 = +y, 4 = +z). Every cube uses the same diagonal, so neighbouring
/// cubes split their shared face the same way and the surface has no cracks.
const CUBE_TETS: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 3, 2, 7],
    [0, 2, 6, 7],
    [0, 6, 4, 7],
    [0, 4, 5, 7],
    [0, 5, 1, 7],
];

/// Samples `field` on a grid over the box `[-half, half]` with `resolution` cells along
/// its longest side and returns the surface of the largest connected piece of the
/// solid `field > 0`, outward-oriented, in the field's coordinates. `None` when the
/// solid misses every sample.
pub fn mesh_implicit(
    field: &dyn Fn(&Vector3<f64>) -> f64,
    half: Vector3<f64>,
    resolution: usize,
) -> Option<Mesh> {
    let resolution = resolution.clamp(4, 256);
    let cell = 2.0 * half.max() / resolution as f64;
    // One extra cell on every side, where the field is forced negative.
    let dims = half.map(|h| (2.0 * h / cell).ceil() as usize + 3);
    let origin = -half - Vector3::repeat(cell);
    let index = |i: usize, j: usize, k: usize| (k * dims.y + j) * dims.x + i;
    let position =
        |i: usize, j: usize, k: usize| origin + Vector3::new(i as f64, j as f64, k as f64) * cell;
    let mut values = vec![0.0f64; dims.x * dims.y * dims.z];
    let mut any_inside = false;
    for k in 0..dims.z {
        for j in 0..dims.y {
            for i in 0..dims.x {
                let border = i == 0
                    || j == 0
                    || k == 0
                    || i + 1 == dims.x
                    || j + 1 == dims.y
                    || k + 1 == dims.z;
                let v = if border {
                    -1.0
                } else {
                    let v = field(&position(i, j, k));
                    // Exact zeros (and NaN) would make the level set touch a sample.
                    if v.is_nan() || v == 0.0 { -1e-12 } else { v }
                };
                any_inside |= v > 0.0;
                values[index(i, j, k)] = v;
            }
        }
    }
    if !any_inside {
        return None;
    }

    let mut vertices: Vec<Point3<f32>> = Vec::new();
    let mut edge_vertex: HashMap<(usize, usize), u32> = HashMap::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut corner_pos = [Vector3::zeros(); 8];
    for k in 0..dims.z - 1 {
        for j in 0..dims.y - 1 {
            for i in 0..dims.x - 1 {
                let mut ids = [0usize; 8];
                let mut inside_count = 0;
                for (c, id) in ids.iter_mut().enumerate() {
                    let (di, dj, dk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
                    *id = index(i + di, j + dj, k + dk);
                    corner_pos[c] = position(i + di, j + dj, k + dk);
                    inside_count += usize::from(values[*id] > 0.0);
                }
                if inside_count == 0 || inside_count == 8 {
                    continue;
                }
                for tet in CUBE_TETS {
                    let ids4 = tet.map(|c| ids[c]);
                    let pos4 = tet.map(|c| corner_pos[c]);
                    polygonise_tet(
                        &ids4,
                        &pos4,
                        &values,
                        &mut vertices,
                        &mut edge_vertex,
                        &mut triangles,
                    );
                }
            }
        }
    }
    let mesh = largest_component(vertices, triangles);
    (!mesh.triangles.is_empty()).then_some(mesh)
}

/// The surface's pieces inside one tetrahedron: none, one triangle, or a quad as two.
fn polygonise_tet(
    ids: &[usize; 4],
    pos: &[Vector3<f64>; 4],
    values: &[f64],
    vertices: &mut Vec<Point3<f32>>,
    edge_vertex: &mut HashMap<(usize, usize), u32>,
    triangles: &mut Vec<[u32; 3]>,
) {
    let inside: Vec<usize> = (0..4).filter(|&a| values[ids[a]] > 0.0).collect();
    let outside: Vec<usize> = (0..4).filter(|&a| values[ids[a]] <= 0.0).collect();
    if inside.is_empty() || outside.is_empty() {
        return;
    }
    let mut crossing = |a: usize, b: usize| -> (u32, Vector3<f64>) {
        let (ga, gb) = (ids[a], ids[b]);
        let key = (ga.min(gb), ga.max(gb));
        let (va, vb) = (values[ga], values[gb]);
        // Keep the crossing off the samples so no triangle collapses to a point.
        let t = (va / (va - vb)).clamp(0.02, 0.98);
        let p = pos[a] + (pos[b] - pos[a]) * t;
        let id = *edge_vertex.entry(key).or_insert_with(|| {
            vertices.push(Point3::from(p.cast::<f32>()));
            (vertices.len() - 1) as u32
        });
        (id, vertices[id as usize].coords.cast::<f64>())
    };
    let centre =
        |set: &[usize]| set.iter().map(|&a| pos[a]).sum::<Vector3<f64>>() / set.len() as f64;
    let outward = centre(&outside) - centre(&inside);
    let mut emit = |tri: [(u32, Vector3<f64>); 3]| {
        let n = (tri[1].1 - tri[0].1).cross(&(tri[2].1 - tri[0].1));
        if n.dot(&outward) >= 0.0 {
            triangles.push([tri[0].0, tri[1].0, tri[2].0]);
        } else {
            triangles.push([tri[0].0, tri[2].0, tri[1].0]);
        }
    };
    match (inside.len(), outside.len()) {
        (1, 3) => {
            let a = inside[0];
            emit([
                crossing(a, outside[0]),
                crossing(a, outside[1]),
                crossing(a, outside[2]),
            ]);
        }
        (3, 1) => {
            let d = outside[0];
            emit([
                crossing(inside[0], d),
                crossing(inside[1], d),
                crossing(inside[2], d),
            ]);
        }
        _ => {
            let (a, b, c, d) = (inside[0], inside[1], outside[0], outside[1]);
            // The quad's corners in cyclic order: ac, ad, bd, bc.
            let q = [
                crossing(a, c),
                crossing(a, d),
                crossing(b, d),
                crossing(b, c),
            ];
            emit([q[0], q[1], q[2]]);
            emit([q[0], q[2], q[3]]);
        }
    }
}

/// The connected piece (through shared vertices) with the most triangles, re-indexed.
fn largest_component(vertices: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Mesh {
    let mut parent: Vec<u32> = (0..vertices.len() as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for t in &triangles {
        for e in [(t[0], t[1]), (t[1], t[2])] {
            let (ra, rb) = (find(&mut parent, e.0), find(&mut parent, e.1));
            if ra != rb {
                parent[ra as usize] = rb;
            }
        }
    }
    let mut count: HashMap<u32, usize> = HashMap::new();
    for t in &triangles {
        *count.entry(find(&mut parent, t[0])).or_default() += 1;
    }
    let Some(best) = count
        .iter()
        .max_by_key(|(root, n)| (**n, std::cmp::Reverse(**root)))
        .map(|(root, _)| *root)
    else {
        return Mesh::default();
    };
    let mut remap = vec![u32::MAX; vertices.len()];
    let mut out = Mesh::default();
    for t in &triangles {
        if find(&mut parent, t[0]) != best {
            continue;
        }
        let tri = t.map(|v| {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = out.vertices.len() as u32;
                out.vertices.push(vertices[v as usize]);
            }
            remap[v as usize]
        });
        out.triangles.push(tri);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sphere_is_closed_outward_with_the_right_volume() {
        let r = 0.03;
        let m = mesh_implicit(&|p| r - p.norm(), Vector3::repeat(0.035), 40).unwrap();
        m.check_closed_oriented().unwrap();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let v = m.signed_volume();
        assert!((v - exact).abs() < 0.03 * exact, "volume {v} vs {exact}");
    }

    #[test]
    fn shapes_leaving_the_box_are_closed_by_it() {
        // A slab wider than the box: cut by the boundary, still closed.
        let m = mesh_implicit(&|p| 0.01 - p.z.abs(), Vector3::repeat(0.03), 16).unwrap();
        m.check_closed_oriented().unwrap();
        assert!(m.signed_volume() > 0.0);
    }

    #[test]
    fn only_the_largest_piece_is_kept() {
        let two = |p: &Vector3<f64>| {
            let a = 0.02 - (p - Vector3::new(-0.03, 0.0, 0.0)).norm();
            let b = 0.01 - (p - Vector3::new(0.03, 0.0, 0.0)).norm();
            a.max(b)
        };
        let m = mesh_implicit(&two, Vector3::new(0.06, 0.03, 0.03), 48).unwrap();
        m.check_closed_oriented().unwrap();
        let (lo, hi) = m.bounds();
        assert!(hi.x < 0.0 && lo.x < -0.045, "{lo:?} {hi:?}");
    }

    #[test]
    fn an_empty_field_gives_none() {
        assert!(mesh_implicit(&|_| -1.0, Vector3::repeat(0.01), 8).is_none());
    }
}
