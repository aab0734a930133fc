//! PointNet++ single-scale-grouping backbone, batched over grasps that share one cloud.
//!
//! Farthest point sampling and ball queries depend only on distances, so they are
//! computed once per object cloud ([`ObjectGrouping`]) and stay valid under the rotation
//! into the approach space. A batch of M samples then only materialises the grouped
//! relative coordinates and gather indices ([`BatchGrouping`]); every sample's network
//! work is one batched matmul chain.
//!
//! A sample may carry a per-sample *prefix* of extra points (the discriminator's 6
//! gripper control points). Prefix points are kept at every level: they are always
//! centroids, and they come first in every ball query, so the grasp reaches the global
//! feature even when it is far from the object (the reference code runs FPS on the
//! union instead, which cannot share indices across grasps).

use candle_core::{Device, Module, Tensor};
use candle_nn::{Linear, VarBuilder};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

mod fused;
mod grid;

use grid::PointGrid;
use rayon::prelude::*;

/// One set-abstraction level.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetAbstractionConfig {
    /// Object centroids chosen by farthest point sampling.
    pub npoint: usize,
    /// Ball radius in metres.
    pub radius: f32,
    /// Points per ball (the first found in index order, padded with the first).
    pub nsample: usize,
    /// Widths of the shared MLP.
    pub mlp: Vec<usize>,
}

/// PointNet++ SSG: set-abstraction levels, a group-all level, then fully connected layers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointNet2Config {
    /// Points of the input cloud (clouds are resampled to exactly this many).
    pub num_points: usize,
    pub levels: Vec<SetAbstractionConfig>,
    /// Shared MLP of the group-all level.
    pub global_mlp: Vec<usize>,
    /// Fully connected layers after the global max-pool.
    pub fc: Vec<usize>,
    /// Positions fed to the group-all level are divided by this (metres).
    pub global_scale: f32,
}

impl PointNet2Config {
    /// The reference SSG sizes of 6-DoF GraspNet / CAPGrasp (about 0.7 GFLOP per sample).
    pub fn reference() -> Self {
        Self {
            num_points: 1024,
            levels: vec![
                SetAbstractionConfig {
                    npoint: 128,
                    radius: 0.02,
                    nsample: 64,
                    mlp: vec![64, 64, 128],
                },
                SetAbstractionConfig {
                    npoint: 32,
                    radius: 0.04,
                    nsample: 128,
                    mlp: vec![128, 128, 256],
                },
            ],
            global_mlp: vec![256, 256, 512],
            fc: vec![1024, 1024],
            global_scale: 0.1,
        }
    }

    /// A narrow configuration that trains on 2 CPU cores (about 10 MFLOP per decoded
    /// grasp, 12.5 MFLOP per discriminator score). Radii are larger than the reference
    /// because there are fewer centroids; balls hold 8 points.
    pub fn small() -> Self {
        Self {
            num_points: 1024,
            levels: vec![
                SetAbstractionConfig {
                    npoint: 64,
                    radius: 0.03,
                    nsample: 8,
                    mlp: vec![32, 32, 64],
                },
                SetAbstractionConfig {
                    npoint: 16,
                    radius: 0.06,
                    nsample: 8,
                    mlp: vec![64, 64, 128],
                },
            ],
            global_mlp: vec![128, 128, 256],
            fc: vec![256, 256],
            global_scale: 0.1,
        }
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |s: String| Err(ModelError::BadConfig(s));
        if self.num_points == 0 {
            return bad("num_points must be positive".into());
        }
        let mut prev = self.num_points;
        for (i, l) in self.levels.iter().enumerate() {
            if l.npoint == 0 || l.npoint > prev {
                return bad(format!(
                    "level {i}: npoint {} must be in 1..={prev}",
                    l.npoint
                ));
            }
            if l.nsample == 0 || !(l.radius.is_finite() && l.radius > 0.0) {
                return bad(format!("level {i}: nsample and radius must be positive"));
            }
            if l.mlp.is_empty() || l.mlp.contains(&0) {
                return bad(format!("level {i}: the MLP needs non-zero widths"));
            }
            prev = l.npoint;
        }
        if self.global_mlp.is_empty() || self.global_mlp.contains(&0) || self.fc.contains(&0) {
            return bad("global MLP and FC widths must be non-zero".into());
        }
        if !(self.global_scale.is_finite() && self.global_scale > 0.0) {
            return bad("global_scale must be positive".into());
        }
        Ok(())
    }

    /// Multiply-add FLOPs (2 per MAC) of one sample's forward pass through the shared
    /// MLPs and FC layers; `sample_features` and `prefix` as in [`PointNet2::new`].
    pub fn flops_per_sample(&self, sample_features: usize, prefix: usize) -> f64 {
        let mlp = |input: usize, widths: &[usize]| -> f64 {
            let mut c = input;
            let mut f = 0.0;
            for &w in widths {
                f += 2.0 * (c * w) as f64;
                c = w;
            }
            f
        };
        let mut total = 0.0;
        let mut c = 3 + usize::from(prefix > 0) + sample_features;
        let mut points = prefix + self.num_points;
        for l in &self.levels {
            let groups = (prefix + l.npoint) * l.nsample;
            total += groups as f64 * mlp(c, &l.mlp);
            c = 3 + l.mlp.last().copied().unwrap_or(0);
            points = prefix + l.npoint;
        }
        total += points as f64 * mlp(c, &self.global_mlp);
        total += mlp(self.global_mlp.last().copied().unwrap_or(0), &self.fc);
        total
    }

    /// Width of the backbone's output feature.
    pub fn out_dim(&self) -> usize {
        *self
            .fc
            .last()
            .unwrap_or(self.global_mlp.last().unwrap_or(&0))
    }
}

/// Farthest point sampling starting at index 0: `n` indices into `points`.
/// When `n` exceeds the number of points, the sampled order repeats cyclically.
pub fn farthest_point_sample(points: &[Point3<f32>], n: usize) -> Vec<usize> {
    let len = points.len();
    if len == 0 || n == 0 {
        return Vec::new();
    }
    let take = n.min(len);
    let mut chosen = Vec::with_capacity(n);
    let mut dist = vec![f32::INFINITY; len];
    let mut current = 0usize;
    for _ in 0..take {
        chosen.push(current);
        let c = points[current];
        let mut best = (0usize, -1.0f32);
        for (i, p) in points.iter().enumerate() {
            let d = (p - c).norm_squared();
            if d < dist[i] {
                dist[i] = d;
            }
            if dist[i] > best.1 {
                best = (i, dist[i]);
            }
        }
        current = best.0;
    }
    for i in take..n {
        chosen.push(chosen[i % take]);
    }
    chosen
}

/// Indices (in index order) of the first `nsample` points within `radius` of `center`.
fn ball(points: &[Point3<f32>], center: &Point3<f32>, r2: f32, nsample: usize, out: &mut Vec<u32>) {
    for (i, p) in points.iter().enumerate() {
        if out.len() >= nsample {
            break;
        }
        if (p - center).norm_squared() < r2 {
            out.push(i as u32);
        }
    }
}

/// The rotation-invariant part of the grouping of one object cloud.
#[derive(Clone, Debug)]
pub struct ObjectGrouping {
    /// Per level: the level's object centroids as indices into the cloud (level 0 points).
    centroids: Vec<Vec<u32>>,
    /// Per level: object neighbours of each object centroid, as indices into the
    /// previous level's object points, unpadded.
    neighbours: Vec<Vec<Vec<u32>>>,
}

impl ObjectGrouping {
    /// `cloud` must have exactly `config.num_points` points.
    pub fn new(config: &PointNet2Config, cloud: &[Point3<f32>]) -> Result<Self, ModelError> {
        if cloud.len() != config.num_points {
            return Err(ModelError::BadInput(format!(
                "the backbone expects {} points, got {}",
                config.num_points,
                cloud.len()
            )));
        }
        let mut centroids = Vec::new();
        let mut neighbours = Vec::new();
        let mut prev: Vec<u32> = (0..cloud.len() as u32).collect();
        for l in &config.levels {
            let prev_pts: Vec<Point3<f32>> = prev.iter().map(|&i| cloud[i as usize]).collect();
            let fps = farthest_point_sample(&prev_pts, l.npoint);
            let r2 = l.radius * l.radius;
            let mut nb = Vec::with_capacity(fps.len());
            for &c in &fps {
                let mut out = Vec::with_capacity(l.nsample);
                ball(&prev_pts, &prev_pts[c], r2, l.nsample, &mut out);
                nb.push(out);
            }
            let cur: Vec<u32> = fps.iter().map(|&i| prev[i]).collect();
            neighbours.push(nb);
            centroids.push(cur.clone());
            prev = cur;
        }
        Ok(Self {
            centroids,
            neighbours,
        })
    }
}

/// One sample of a batch: a cloud in the network's frame (the approach space), its
/// grouping, and the optional prefix points.
pub struct GroupingSample<'a> {
    pub grouping: &'a ObjectGrouping,
    pub cloud: &'a [Point3<f32>],
    pub prefix: &'a [Point3<f32>],
}

/// Gather indices of one level of a batch, kept as plain vectors: the candle graph turns
/// them into index tensors, the fused inference path reads them directly.
struct LevelIndices {
    /// (M * K * S) indices of the grouped points into the flattened (M * P0, 3)
    /// level-0 positions (prefix first, then the cloud).
    points: Vec<u32>,
    /// (M * K) indices of the centroids into the same positions.
    centres: Vec<u32>,
    /// (M * K * S) indices into the previous level's flattened features (level >= 1).
    features: Option<Vec<u32>>,
    /// (M * K * S) flag: the grouped point is a prefix point (level 0 with a prefix).
    flag: Option<Vec<f32>>,
    /// (M * K), only when every sample has the same cloud and grouping: the group is an
    /// object centroid's ball with only object points, down to level 0. Such a group has
    /// the same input in every sample (when no per-sample features are broadcast), so
    /// the fused path computes it once per batch instead of once per sample.
    object_only: Option<Vec<bool>>,
    shape: (usize, usize),
    radius: f32,
}

/// The grouping of a batch as gather indices. Coordinates are gathered inside the
/// network from a positions tensor, so gradients reach prefix points (gradient
/// refinement differentiates the discriminator through the control points).
pub struct BatchGrouping {
    batch: usize,
    prefix: usize,
    num_points: usize,
    levels: Vec<LevelIndices>,
    /// (M * P_last) indices of the last level's points into the level-0 positions.
    global: Vec<u32>,
    global_points: usize,
    device: Device,
    /// Set by [`BatchGrouping::for_inference`].
    inference: bool,
}

/// One sample's gather indices of one level (the per-sample rows of [`LevelIndices`]).
struct SampleLevel {
    points: Vec<u32>,
    centres: Vec<u32>,
    features: Vec<u32>,
    flag: Vec<f32>,
    object_only: Vec<bool>,
}

/// The previous level's object points of one level, for the balls of prefix centroids.
struct LevelPoints {
    points: Vec<Point3<f32>>,
    grid: Option<PointGrid>,
}

/// Fewest points a grid is built over: below it the linear scan is as fast.
const GRID_MIN_POINTS: usize = 128;

/// What the per-sample grouping of a batch shares.
struct GroupingContext<'a> {
    config: &'a PointNet2Config,
    q: usize,
    p0: usize,
    one_object: bool,
    /// Per level, (c * q + j): prefix point j is in prefix centroid c's ball.
    rigid: Option<&'a [Vec<bool>]>,
}

impl GroupingContext<'_> {
    /// Per level, the previous level's object points (and a grid over them when they
    /// are many); empty without a prefix, where no ball is searched.
    fn grids(&self, s: &GroupingSample<'_>) -> Vec<LevelPoints> {
        if self.q == 0 {
            return Vec::new();
        }
        self.config
            .levels
            .iter()
            .enumerate()
            .map(|(li, l)| {
                let points: Vec<Point3<f32>> = match li {
                    0 => s.cloud.to_vec(),
                    _ => s.grouping.centroids[li - 1]
                        .iter()
                        .map(|&i| s.cloud[i as usize])
                        .collect(),
                };
                let grid =
                    (points.len() >= GRID_MIN_POINTS).then(|| PointGrid::new(&points, l.radius));
                LevelPoints { points, grid }
            })
            .collect()
    }

    /// Gather indices of sample `si` at every level.
    fn sample(
        &self,
        si: usize,
        s: &GroupingSample<'_>,
        objects: &[LevelPoints],
    ) -> Vec<SampleLevel> {
        let q = self.q;
        let base = (si * self.p0) as u32;
        let levels = &self.config.levels;
        let mut out: Vec<SampleLevel> = Vec::with_capacity(levels.len());
        let mut group: Vec<u32> = Vec::new();
        let mut found: Vec<u32> = Vec::new();
        for (li, l) in levels.iter().enumerate() {
            let k = q + l.npoint;
            let s_n = l.nsample;
            let r2 = l.radius * l.radius;
            let prev_obj: Option<&[u32]> = (li > 0).then(|| &s.grouping.centroids[li - 1][..]);
            let prev_p = q + prev_obj.map_or(self.config.num_points, <[u32]>::len);
            // Level-0 index of a previous-level point (prefix first, then objects).
            let to_level0 = |g: u32| -> u32 {
                if (g as usize) < q {
                    g
                } else {
                    let i = g - q as u32;
                    q as u32 + prev_obj.map_or(i, |o| o[i as usize])
                }
            };
            let centres = &s.grouping.centroids[li];
            let rows = k * s_n;
            let mut lv = SampleLevel {
                points: Vec::with_capacity(rows),
                centres: Vec::with_capacity(k),
                features: Vec::with_capacity(if li > 0 { rows } else { 0 }),
                flag: Vec::with_capacity(if li == 0 && q > 0 { rows } else { 0 }),
                object_only: Vec::with_capacity(if self.one_object { k } else { 0 }),
            };
            for c in 0..k {
                group.clear();
                let (centre, centre0) = if c < q {
                    (s.prefix[c], c as u32)
                } else {
                    let i = centres[c - q];
                    (s.cloud[i as usize], q as u32 + i)
                };
                match self.rigid {
                    Some(rigid) if c < q => {
                        let within = &rigid[li][c * q..(c + 1) * q];
                        for (j, _) in within.iter().enumerate().filter(|(_, w)| **w) {
                            if group.len() < s_n {
                                group.push(j as u32);
                            }
                        }
                    }
                    _ => {
                        for (j, p) in s.prefix.iter().enumerate() {
                            if group.len() < s_n && (p - centre).norm_squared() < r2 {
                                group.push(j as u32);
                            }
                        }
                    }
                }
                if c < q {
                    found.clear();
                    let want = s_n - group.len();
                    let obj = &objects[li];
                    match &obj.grid {
                        Some(grid) => {
                            grid.ball(&obj.points, &centre, l.radius, r2, want, &mut found)
                        }
                        None => ball(&obj.points, &centre, r2, want, &mut found),
                    }
                    group.extend(found.iter().map(|&i| i + q as u32));
                } else {
                    for &i in &s.grouping.neighbours[li][c - q] {
                        if group.len() >= s_n {
                            break;
                        }
                        group.push(i + q as u32);
                    }
                }
                // A centroid is itself a previous-level point; this only guards
                // against rounding at the radius.
                if group.is_empty() {
                    group.push(if c < q { c as u32 } else { q as u32 });
                }
                let first = group[0];
                group.resize(s_n, first);
                if self.one_object {
                    let prev_only = out.last().map(|p| &p.object_only);
                    lv.object_only.push(
                        c >= q
                            && group.iter().all(|&g| {
                                g as usize >= q && prev_only.is_none_or(|p| p[g as usize])
                            }),
                    );
                }
                lv.centres.push(base + centre0);
                for &g in &group {
                    lv.points.push(base + to_level0(g));
                    if li > 0 {
                        lv.features.push((si * prev_p) as u32 + g);
                    }
                    if li == 0 && q > 0 {
                        lv.flag.push(if (g as usize) < q { 1f32 } else { 0.0 });
                    }
                }
            }
            out.push(lv);
        }
        out
    }
}

impl BatchGrouping {
    /// The grouping of a batch. Between two prefix points, ball membership is decided by
    /// their distance in each sample's prefix (see [`BatchGrouping::with_rigid_prefix`]
    /// for prefixes that are one rigid shape).
    pub fn new(
        config: &PointNet2Config,
        samples: &[GroupingSample<'_>],
        device: &Device,
    ) -> Result<Self, ModelError> {
        Self::build(config, samples, None, device)
    }

    /// The grouping of a batch whose prefixes are all placements of one rigid `shape`
    /// (the discriminator's gripper control points in the gripper frame): whether a
    /// prefix point lies in another prefix point's ball is decided once, from the
    /// distance in `shape` (f64), instead of per sample from the f32 placed points.
    ///
    /// Why: a rigid distance that equals a ball radius (two Panda control points are
    /// exactly 3 cm apart, the shipped first radius) is a tie that f32 rounding of the
    /// placed points breaks one way or the other from pose to pose, so the network's
    /// input, and D, jumped for sub-micrometre moves. Decided in the shape, the tie
    /// follows the ball's strict `<`: a point at exactly the radius is outside, in every
    /// pose. Distances between prefix and object points are unaffected.
    pub fn with_rigid_prefix(
        config: &PointNet2Config,
        samples: &[GroupingSample<'_>],
        shape: &[Point3<f64>],
        device: &Device,
    ) -> Result<Self, ModelError> {
        Self::build(config, samples, Some(shape), device)
    }

    fn build(
        config: &PointNet2Config,
        samples: &[GroupingSample<'_>],
        shape: Option<&[Point3<f64>]>,
        device: &Device,
    ) -> Result<Self, ModelError> {
        let m = samples.len();
        if m == 0 {
            return Err(ModelError::BadInput("empty batch".into()));
        }
        let q = samples[0].prefix.len();
        if samples
            .iter()
            .any(|s| s.prefix.len() != q || s.cloud.len() != config.num_points)
        {
            return Err(ModelError::BadInput(
                "all samples of a batch need the same cloud size and prefix length".into(),
            ));
        }
        if let Some(shape) = shape
            && shape.len() != q
        {
            return Err(ModelError::BadInput(format!(
                "the rigid prefix shape has {} points, the samples {q}",
                shape.len()
            )));
        }
        let p0 = q + config.num_points;
        let one_object = samples.iter().all(|s| {
            std::ptr::eq(s.grouping, samples[0].grouping) && std::ptr::eq(s.cloud, samples[0].cloud)
        });
        // Per level, (c, j) -> prefix point j is in prefix centroid c's ball (rigid shape).
        let rigid: Option<Vec<Vec<bool>>> = shape.map(|shape| {
            config
                .levels
                .iter()
                .map(|l| {
                    let r2 = f64::from(l.radius) * f64::from(l.radius);
                    let mut w = Vec::with_capacity(q * q);
                    for c in shape {
                        w.extend(shape.iter().map(|p| (p - c).norm_squared() < r2));
                    }
                    w
                })
                .collect()
        });
        let context = GroupingContext {
            config,
            q,
            p0,
            one_object,
            rigid: rigid.as_deref(),
        };
        // The grid over one shared cloud serves every sample; otherwise each sample
        // builds its own.
        let shared_grids = one_object.then(|| context.grids(&samples[0]));
        let per_sample: Vec<Vec<SampleLevel>> = samples
            .par_iter()
            .enumerate()
            .map(|(si, s)| match &shared_grids {
                Some(grids) => context.sample(si, s, grids),
                None => context.sample(si, s, &context.grids(s)),
            })
            .collect();
        let mut levels = Vec::with_capacity(config.levels.len());
        for (li, l) in config.levels.iter().enumerate() {
            let k = q + l.npoint;
            let s_n = l.nsample;
            let cat_u32 = |f: fn(&SampleLevel) -> &Vec<u32>| -> Vec<u32> {
                let mut v = Vec::with_capacity(m * k * s_n);
                for s in &per_sample {
                    v.extend_from_slice(f(&s[li]));
                }
                v
            };
            let points = cat_u32(|s| &s.points);
            let centres = cat_u32(|s| &s.centres);
            let features = (li > 0).then(|| cat_u32(|s| &s.features));
            let flag = (li == 0 && q > 0).then(|| {
                let mut v = Vec::with_capacity(m * k * s_n);
                for s in &per_sample {
                    v.extend_from_slice(&s[li].flag);
                }
                v
            });
            let object_only = one_object.then(|| {
                let mut v = Vec::with_capacity(m * k);
                for s in &per_sample {
                    v.extend_from_slice(&s[li].object_only);
                }
                v
            });
            levels.push(LevelIndices {
                points,
                centres,
                features,
                flag,
                object_only,
                shape: (k, s_n),
                radius: l.radius,
            });
        }
        let last = q + config.levels.last().map_or(config.num_points, |l| l.npoint);
        let mut global = Vec::with_capacity(m * last);
        for (si, s) in samples.iter().enumerate() {
            let base = (si * p0) as u32;
            global.extend((0..q as u32).map(|j| base + j));
            match s.grouping.centroids.last() {
                Some(obj) => global.extend(obj.iter().map(|&i| base + q as u32 + i)),
                None => global.extend((0..config.num_points as u32).map(|i| base + q as u32 + i)),
            }
        }
        Ok(Self {
            batch: m,
            prefix: q,
            num_points: config.num_points,
            levels,
            global,
            global_points: last,
            device: device.clone(),
            inference: false,
        })
    }

    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Marks the batch as inference-only: [`PointNet2::forward`] over it takes the fused
    /// path ([`PointNet2::forward_fused`]), several times faster with the same outputs,
    /// but recording no autograd graph, so no gradient flows through the backbone.
    /// Sampling and scoring use it; training and gradient refinement must not. The mark
    /// travels with the batch (not with a thread), so work that rayon interleaves on the
    /// same thread is unaffected.
    pub fn for_inference(mut self) -> Self {
        self.inference = true;
        self
    }

    /// The (M, P0, 3) positions tensor this grouping expects: prefix points first
    /// (`prefix`: (M, Q, 3)), then the clouds (M, N, 3).
    pub fn positions(
        &self,
        prefix: Option<&Tensor>,
        clouds: &Tensor,
    ) -> candle_core::Result<Tensor> {
        match prefix {
            Some(p) if self.prefix > 0 => Tensor::cat(&[p, clouds], 1),
            _ => Ok(clouds.clone()),
        }
    }

    /// Clouds of a batch as an (M, N, 3) tensor.
    pub fn clouds_tensor(
        clouds: &[&[Point3<f32>]],
        device: &Device,
    ) -> candle_core::Result<Tensor> {
        let n = clouds.first().map_or(0, |c| c.len());
        let mut v = Vec::with_capacity(clouds.len() * n * 3);
        for c in clouds {
            for p in c.iter() {
                v.extend_from_slice(&[p.x, p.y, p.z]);
            }
        }
        Tensor::from_vec(v, (clouds.len(), n, 3), device)
    }
}

/// Gripper prefix points of a batch as an (M, Q, 3) tensor.
pub fn points_tensor(prefix: &[Vec<Point3<f32>>], device: &Device) -> candle_core::Result<Tensor> {
    let q = prefix.first().map_or(0, |c| c.len());
    let mut v = Vec::with_capacity(prefix.len() * q * 3);
    for c in prefix {
        for p in c {
            v.extend_from_slice(&[p.x, p.y, p.z]);
        }
    }
    Tensor::from_vec(v, (prefix.len(), q, 3), device)
}

/// A shared MLP applied on the last dimension (flattened to one matmul per layer).
#[derive(Clone, Debug)]
pub struct SharedMlp {
    layers: Vec<Linear>,
    /// Whether the last layer is followed by a ReLU.
    relu_last: bool,
}

impl SharedMlp {
    pub fn new(
        input: usize,
        widths: &[usize],
        relu_last: bool,
        vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        let mut layers = Vec::with_capacity(widths.len());
        let mut c = input;
        for (i, &w) in widths.iter().enumerate() {
            layers.push(candle_nn::linear(c, w, vb.pp(i.to_string()))?);
            c = w;
        }
        Ok(Self { layers, relu_last })
    }

    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dims = x.dims().to_vec();
        let rows: usize = dims[..dims.len() - 1].iter().product();
        let mut h = x.reshape((rows, dims[dims.len() - 1]))?;
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i + 1 < n || self.relu_last {
                h = h.relu()?;
            }
        }
        let mut out = dims;
        let last = out.len() - 1;
        out[last] = h.dim(1)?;
        h.reshape(out)
    }
}

/// The PointNet++ backbone: per-sample features in, one global feature per sample out.
#[derive(Clone, Debug)]
pub struct PointNet2 {
    config: PointNet2Config,
    levels: Vec<SharedMlp>,
    global: SharedMlp,
    fc: Option<SharedMlp>,
}

impl PointNet2 {
    /// `sample_features`: width of the per-sample vector broadcast to every input point
    /// (z + alpha, grasp + alpha); `prefix`: whether samples carry prefix points.
    pub fn new(
        config: &PointNet2Config,
        sample_features: usize,
        prefix: bool,
        vb: VarBuilder,
    ) -> Result<Self, ModelError> {
        config.validate()?;
        let mut levels = Vec::new();
        let mut c = 3 + usize::from(prefix) + sample_features;
        for (i, l) in config.levels.iter().enumerate() {
            levels.push(SharedMlp::new(c, &l.mlp, true, vb.pp(format!("sa{i}")))?);
            c = 3 + *l.mlp.last().unwrap_or(&0);
        }
        if config.levels.is_empty() {
            c = 3 + usize::from(prefix) + sample_features;
        }
        let global = SharedMlp::new(c, &config.global_mlp, true, vb.pp("global"))?;
        let fc = if config.fc.is_empty() {
            None
        } else {
            Some(SharedMlp::new(
                *config.global_mlp.last().unwrap_or(&0),
                &config.fc,
                true,
                vb.pp("fc"),
            )?)
        };
        Ok(Self {
            config: config.clone(),
            levels,
            global,
            fc,
        })
    }

    pub fn config(&self) -> &PointNet2Config {
        &self.config
    }

    /// `positions`: (M, Q + N, 3) from [`BatchGrouping::positions`];
    /// `sample_features`: (M, F), or `None` when the network was built with F = 0.
    pub fn forward(
        &self,
        g: &BatchGrouping,
        positions: &Tensor,
        sample_features: Option<&Tensor>,
    ) -> candle_core::Result<Tensor> {
        if g.inference {
            return self.forward_fused(g, positions, sample_features);
        }
        let m = g.batch;
        let p0 = g.prefix + g.num_points;
        let flat = positions.reshape((m * p0, 3))?;
        let dev = &g.device;
        let mut feats: Option<Tensor> = None;
        for (li, (mlp, idx)) in self.levels.iter().zip(&g.levels).enumerate() {
            let (k, s) = idx.shape;
            let points = Tensor::from_slice(&idx.points, m * k * s, dev)?;
            let centres = Tensor::from_slice(&idx.centres, m * k, dev)?;
            let grouped = flat.index_select(&points, 0)?.reshape((m, k, s, 3))?;
            let centres = flat.index_select(&centres, 0)?.reshape((m, k, 1, 3))?;
            let rel = (grouped.broadcast_sub(&centres)? * (1.0 / idx.radius as f64))?;
            let mut parts = vec![rel];
            if let Some(f) = &idx.flag {
                parts.push(Tensor::from_slice(f, (m, k, s, 1), dev)?);
            }
            if li == 0 {
                if let Some(f) = sample_features {
                    let c = f.dim(1)?;
                    parts.push(
                        f.reshape((m, 1, 1, c))?
                            .broadcast_as((m, k, s, c))?
                            .contiguous()?,
                    );
                }
            } else if let (Some(prev), Some(fi)) = (&feats, &idx.features) {
                let (_, p, c) = prev.dims3()?;
                let fi = Tensor::from_slice(fi, m * k * s, dev)?;
                parts.push(
                    prev.reshape((m * p, c))?
                        .index_select(&fi, 0)?
                        .reshape((m, k, s, c))?,
                );
            }
            let input = Tensor::cat(&parts, 3)?;
            feats = Some(mlp.forward(&input)?.max(2)?);
        }
        let p = g.global_points;
        let global = Tensor::from_slice(&g.global, m * p, dev)?;
        let xyz = (flat.index_select(&global, 0)?.reshape((m, p, 3))?
            * (1.0 / self.config.global_scale as f64))?;
        let mut parts = vec![xyz];
        match feats {
            Some(f) => parts.push(f),
            None => {
                if g.prefix > 0 {
                    let mut flag = vec![0f32; m * p];
                    for row in flag.chunks_mut(p) {
                        row[..g.prefix].fill(1.0);
                    }
                    parts.push(Tensor::from_vec(flag, (m, p, 1), positions.device())?);
                }
                if let Some(f) = sample_features {
                    let c = f.dim(1)?;
                    parts.push(
                        f.reshape((m, 1, c))?
                            .broadcast_as((m, p, c))?
                            .contiguous()?,
                    );
                }
            }
        }
        let input = Tensor::cat(&parts, 2)?;
        let pooled = self.global.forward(&input)?.max(1)?;
        match &self.fc {
            Some(fc) => fc.forward(&pooled),
            None => Ok(pooled),
        }
    }
}

impl PointNet2 {
    /// The same function as [`PointNet2::forward`] (equal up to float rounding), computed
    /// tile by tile without temporaries or autograd: the output is a plain tensor that
    /// no gradient flows through. Used for sampling and scoring.
    pub fn forward_fused(
        &self,
        g: &BatchGrouping,
        positions: &Tensor,
        sample_features: Option<&Tensor>,
    ) -> candle_core::Result<Tensor> {
        fused::forward(self, g, positions, sample_features)
    }
}

/// Resample a cloud to exactly `n` points: farthest point sampling (repeating when the
/// cloud is smaller). Deterministic.
pub fn resample_cloud(cloud: &[Point3<f32>], n: usize) -> Vec<Point3<f32>> {
    farthest_point_sample(cloud, n)
        .into_iter()
        .map(|i| cloud[i])
        .collect()
}

/// Mean of a cloud (f64 accumulation).
pub fn centroid(cloud: &[Point3<f32>]) -> nalgebra::Vector3<f64> {
    let mut s = nalgebra::Vector3::zeros();
    for p in cloud {
        s += p.coords.cast::<f64>();
    }
    s / cloud.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Tensor};
    use candle_nn::{VarBuilder, VarMap};
    use nalgebra::Point3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// Overwrites every variable with seeded N(0, 0.5) values: reproducible weights
    /// whose biases are non-zero too (candle's own init is unseeded and zero-biased).
    fn seed_varmap(vm: &VarMap, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let data = vm.data().lock().unwrap();
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        for name in names {
            let var = &data[name];
            let n = var.elem_count();
            let v: Vec<f32> = (0..n).map(|_| rng.random_range(-0.5f32..0.5)).collect();
            var.set(&Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap())
                .unwrap();
        }
    }

    fn random_points(rng: &mut ChaCha8Rng, n: usize, extent: f32) -> Vec<Point3<f32>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-extent..extent),
                    rng.random_range(-extent..extent),
                    rng.random_range(-extent..extent),
                )
            })
            .collect()
    }

    fn tiny_config(levels: bool, fc: bool) -> PointNet2Config {
        PointNet2Config {
            num_points: 96,
            levels: if levels {
                vec![
                    SetAbstractionConfig {
                        npoint: 24,
                        radius: 0.04,
                        nsample: 8,
                        mlp: vec![16, 16, 24],
                    },
                    SetAbstractionConfig {
                        npoint: 6,
                        radius: 0.08,
                        nsample: 5,
                        mlp: vec![24, 32],
                    },
                ]
            } else {
                Vec::new()
            },
            global_mlp: vec![32, 40],
            fc: if fc { vec![24, 16] } else { Vec::new() },
            global_scale: 0.1,
        }
    }

    /// Runs the graph and the fused path on the same random batch and compares them.
    fn compare(config: &PointNet2Config, features: usize, prefix: usize, seed: u64) {
        compare_batch(config, features, Prefix::Random(prefix), 0.05, seed);
    }

    /// The prefixes of a test batch.
    enum Prefix {
        /// Random points near and far from the object.
        Random(usize),
        /// The Panda control points at random poses around the object, grouped with
        /// [`BatchGrouping::with_rigid_prefix`].
        Gripper,
    }

    /// A random rigid placement of the control points whose centre is within `reach`.
    fn placed_gripper(rng: &mut ChaCha8Rng, reach: f32) -> Vec<Point3<f32>> {
        let axis = nalgebra::Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0f64),
        );
        let rot = nalgebra::UnitQuaternion::from_scaled_axis(axis * 3.0);
        let t = nalgebra::Vector3::new(
            rng.random_range(-reach..reach) as f64,
            rng.random_range(-reach..reach) as f64,
            rng.random_range(-reach..reach) as f64,
        );
        crate::geometry::PANDA_CONTROL_POINTS
            .iter()
            .map(|p| {
                let c =
                    rot * (nalgebra::Vector3::from(*p) - nalgebra::Vector3::new(0.0, 0.0, 0.09));
                Point3::from(c + t).cast::<f32>()
            })
            .collect()
    }

    /// [`compare`] with a choice of prefixes and cloud extent; returns how many groups
    /// of the last level are shared by all samples and how many are per sample.
    fn compare_batch(
        config: &PointNet2Config,
        features: usize,
        prefix: Prefix,
        extent: f32,
        seed: u64,
    ) -> (usize, usize) {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
        let q = match prefix {
            Prefix::Random(q) => q,
            Prefix::Gripper => crate::geometry::PANDA_CONTROL_POINTS.len(),
        };
        let net = PointNet2::new(config, features, q > 0, vb).unwrap();
        seed_varmap(&vm, seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
        let m = 5;
        let cloud = random_points(&mut rng, config.num_points, extent);
        let grouping = ObjectGrouping::new(config, &cloud).unwrap();
        let prefixes: Vec<Vec<Point3<f32>>> = (0..m)
            .map(|_| match prefix {
                Prefix::Random(q) => random_points(&mut rng, q, 0.09),
                Prefix::Gripper => placed_gripper(&mut rng, extent),
            })
            .collect();
        let rigid = matches!(prefix, Prefix::Gripper);
        let prefix = q;
        let samples: Vec<GroupingSample<'_>> = prefixes
            .iter()
            .map(|p| GroupingSample {
                grouping: &grouping,
                cloud: &cloud,
                prefix: p,
            })
            .collect();
        let shape = crate::conditioning::control_point_shape();
        let g = if rigid {
            BatchGrouping::with_rigid_prefix(config, &samples, &shape, &dev).unwrap()
        } else {
            BatchGrouping::new(config, &samples, &dev).unwrap()
        };
        let counts = g
            .levels
            .last()
            .and_then(|l| l.object_only.as_ref())
            .map_or((0, 0), |o| {
                let shared = o.iter().filter(|&&b| b).count();
                (shared, o.len() - shared)
            });
        if let Some(level) = g.levels.first() {
            // One shared cloud: the fused path shares object-only groups across samples;
            // the comparison must cover both kinds of group.
            let only = level.object_only.as_ref().expect("one cloud, one grouping");
            if prefix > 0 {
                assert!(only.iter().any(|&b| b) && only.iter().any(|&b| !b));
            }
        }
        let clouds = BatchGrouping::clouds_tensor(&vec![&cloud[..]; m], &dev).unwrap();
        let pre = points_tensor(&prefixes, &dev).unwrap();
        let pos = g.positions(Some(&pre), &clouds).unwrap();
        let f = (features > 0).then(|| {
            let v: Vec<f32> = (0..m * features)
                .map(|_| rng.random_range(-1f32..1.0))
                .collect();
            Tensor::from_vec(v, (m, features), &dev).unwrap()
        });

        let graph: Vec<Vec<f32>> = net
            .forward(&g, &pos, f.as_ref())
            .unwrap()
            .to_vec2()
            .unwrap();
        let fused: Vec<Vec<f32>> = net
            .forward_fused(&g, &pos, f.as_ref())
            .unwrap()
            .to_vec2()
            .unwrap();
        let g = g.for_inference();
        let marked: Vec<Vec<f32>> = net
            .forward(&g, &pos, f.as_ref())
            .unwrap()
            .to_vec2()
            .unwrap();
        assert_eq!(fused, marked, "an inference batch takes the fused path");
        assert_eq!(graph.len(), m);
        let mut spread = 0f32;
        for (a, b) in graph.iter().zip(&fused) {
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(b) {
                assert!(
                    (x - y).abs() <= 1e-5 * (1.0 + x.abs()),
                    "graph {x} vs fused {y}"
                );
                spread = spread.max((x - graph[0][0]).abs());
            }
        }
        // Random weights must give a non-degenerate output, or the comparison is empty.
        assert!(spread > 1e-3, "outputs are all equal: {spread}");
        counts
    }

    #[test]
    fn fused_matches_graph_decoder_like() {
        compare(&tiny_config(true, true), 5, 0, 11);
    }

    #[test]
    fn fused_matches_graph_discriminator_like() {
        compare(&tiny_config(true, true), 0, 6, 12);
    }

    #[test]
    fn fused_matches_graph_with_prefix_and_features() {
        compare(&tiny_config(true, false), 3, 2, 13);
    }

    #[test]
    fn fused_matches_graph_without_levels() {
        compare(&tiny_config(false, true), 4, 6, 14);
        compare(&tiny_config(false, false), 2, 0, 15);
    }

    #[test]
    fn fused_matches_graph_at_the_shipped_size() {
        compare(&PointNet2Config::small(), 0, 6, 16);
        compare(&PointNet2Config::small(), 5, 0, 17);
    }

    #[test]
    fn fused_matches_graph_with_gripper_prefixes() {
        compare_batch(&PointNet2Config::small(), 0, Prefix::Gripper, 0.03, 18);
        compare_batch(&tiny_config(true, true), 0, Prefix::Gripper, 0.05, 19);
    }

    #[test]
    fn fused_shares_last_level_rows_across_grasps() {
        // Small balls on a wide cloud: most last-level groups hold no control point, so
        // their group-all rows are computed once per batch. Both kinds must occur.
        let mut config = tiny_config(true, true);
        config.levels[0].radius = 0.02;
        config.levels[1].radius = 0.03;
        let (shared, own) = compare_batch(&config, 0, Prefix::Gripper, 0.08, 21);
        assert!(shared > 0 && own > 0, "{shared} shared, {own} per sample");
    }

    #[test]
    fn fused_gathers_when_a_level_holds_fewer_rows_than_points() {
        // 2 centroids x 3 points read fewer rows than the 24 points of level 1: the
        // rows are gathered instead of the per-point first layer.
        let mut config = tiny_config(true, true);
        config.levels[1].npoint = 2;
        config.levels[1].nsample = 3;
        compare(&config, 4, 0, 22);
        compare_batch(&config, 0, Prefix::Gripper, 0.05, 23);
    }

    #[test]
    fn fused_matches_graph_with_one_layer_levels() {
        let mut config = tiny_config(true, true);
        config.levels[1].mlp = vec![20];
        compare(&config, 3, 0, 24);
        compare_batch(&config, 0, Prefix::Gripper, 0.05, 25);
    }

    /// A cloud, its grouping, and one placed gripper's points per sample.
    type GripperBatch = (Vec<Point3<f32>>, ObjectGrouping, Vec<Vec<Point3<f32>>>);

    fn gripper_batch(config: &PointNet2Config, n: usize, seed: u64) -> GripperBatch {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let cloud = random_points(&mut rng, config.num_points, 0.04);
        let grouping = ObjectGrouping::new(config, &cloud).unwrap();
        let prefixes = (0..n).map(|_| placed_gripper(&mut rng, 0.04)).collect();
        (cloud, grouping, prefixes)
    }

    /// Whether sample `si`'s group of centroid `c` at level 0 holds prefix point `j`.
    fn holds(g: &BatchGrouping, si: usize, c: usize, j: usize) -> bool {
        let (k, s) = g.levels[0].shape;
        let p0 = g.prefix + g.num_points;
        g.levels[0].points[(si * k + c) * s..(si * k + c + 1) * s].contains(&((si * p0 + j) as u32))
    }

    #[test]
    fn rigid_prefix_decides_the_fingertip_tie_in_the_gripper_frame() {
        // Each finger's base and tip are exactly 3 cm apart, the shipped first radius.
        let config = PointNet2Config::small();
        assert_eq!(config.levels[0].radius, 0.03);
        let (cloud, grouping, prefixes) = gripper_batch(&config, 300, 31);
        let samples: Vec<GroupingSample<'_>> = prefixes
            .iter()
            .map(|p| GroupingSample {
                grouping: &grouping,
                cloud: &cloud,
                prefix: p,
            })
            .collect();
        let dev = Device::Cpu;
        let plain = BatchGrouping::new(&config, &samples, &dev).unwrap();
        let shape = crate::conditioning::control_point_shape();
        let rigid = BatchGrouping::with_rigid_prefix(&config, &samples, &shape, &dev).unwrap();
        let pairs = [(2, 4), (4, 2), (3, 5), (5, 3)];
        // With per-sample f32 distances the rounding of each pose decides.
        let inside: usize = pairs
            .iter()
            .map(|&(c, j)| {
                (0..prefixes.len())
                    .filter(|&si| holds(&plain, si, c, j))
                    .count()
            })
            .sum();
        assert!(
            inside > 0 && inside < 4 * prefixes.len(),
            "{inside} of {} memberships",
            4 * prefixes.len()
        );
        // In the shape the tie follows the strict `<`: outside, in every pose; the two
        // origin points (distance 0) stay in each other's ball.
        for si in 0..prefixes.len() {
            for &(c, j) in &pairs {
                assert!(!holds(&rigid, si, c, j));
            }
            assert!(holds(&rigid, si, 0, 1) && holds(&rigid, si, 1, 0));
        }
    }

    #[test]
    fn rigid_prefix_equals_per_sample_distances_away_from_ties() {
        // A shape with no distance near a radius: both rules give the same grouping.
        let config = PointNet2Config::small();
        let mut shape = crate::conditioning::control_point_shape();
        for p in &mut shape[4..] {
            p.z += 0.005;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(41);
        let cloud = random_points(&mut rng, config.num_points, 0.04);
        let grouping = ObjectGrouping::new(&config, &cloud).unwrap();
        let prefixes: Vec<Vec<Point3<f32>>> = (0..50)
            .map(|_| {
                let rot = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0f64),
                ));
                let t = nalgebra::Vector3::new(rng.random_range(-0.05..0.05), 0.01, -0.1);
                shape
                    .iter()
                    .map(|p| Point3::from(rot * p.coords + t).cast::<f32>())
                    .collect()
            })
            .collect();
        let samples: Vec<GroupingSample<'_>> = prefixes
            .iter()
            .map(|p| GroupingSample {
                grouping: &grouping,
                cloud: &cloud,
                prefix: p,
            })
            .collect();
        let dev = Device::Cpu;
        let plain = BatchGrouping::new(&config, &samples, &dev).unwrap();
        let rigid = BatchGrouping::with_rigid_prefix(&config, &samples, &shape, &dev).unwrap();
        for (a, b) in plain.levels.iter().zip(&rigid.levels) {
            assert_eq!(a.points, b.points);
            assert_eq!(a.features, b.features);
            assert_eq!(a.flag, b.flag);
            assert_eq!(a.object_only, b.object_only);
        }
        let short = &shape[..5];
        assert!(BatchGrouping::with_rigid_prefix(&config, &samples, short, &dev).is_err());
    }

    #[test]
    fn groups_are_shared_only_within_one_cloud() {
        let config = tiny_config(true, true);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let a = random_points(&mut rng, config.num_points, 0.05);
        let b = random_points(&mut rng, config.num_points, 0.05);
        let (ga, gb) = (
            ObjectGrouping::new(&config, &a).unwrap(),
            ObjectGrouping::new(&config, &b).unwrap(),
        );
        let sample = |grouping, cloud| GroupingSample {
            grouping,
            cloud,
            prefix: &[],
        };
        let two = [sample(&ga, &a[..]), sample(&gb, &b[..])];
        let g = BatchGrouping::new(&config, &two, &Device::Cpu).unwrap();
        assert!(g.levels.iter().all(|l| l.object_only.is_none()));
        let same = [sample(&ga, &a[..]), sample(&ga, &a[..])];
        let g = BatchGrouping::new(&config, &same, &Device::Cpu).unwrap();
        // Without a prefix every object group is object-only.
        for l in &g.levels {
            assert!(l.object_only.as_ref().unwrap().iter().all(|&b| b));
        }
    }

    #[test]
    fn fused_rejects_a_wrong_positions_shape() {
        let dev = Device::Cpu;
        let config = tiny_config(true, true);
        let vm = VarMap::new();
        let net = PointNet2::new(
            &config,
            0,
            false,
            VarBuilder::from_varmap(&vm, DType::F32, &dev),
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let cloud = random_points(&mut rng, config.num_points, 0.05);
        let grouping = ObjectGrouping::new(&config, &cloud).unwrap();
        let sample = GroupingSample {
            grouping: &grouping,
            cloud: &cloud,
            prefix: &[],
        };
        let g = BatchGrouping::new(&config, &[sample], &dev).unwrap();
        let short = Tensor::zeros((1, 10, 3), DType::F32, &dev).unwrap();
        assert!(net.forward_fused(&g, &short, None).is_err());
    }
}
