//! The backbone's forward pass for inference, fused: the same math as the candle graph of
//! [`PointNet2::forward`](super::PointNet2::forward), without autograd.
//!
//! Why: at the shipped widths (32-256 channels) the graph spends most of its time outside
//! the matmuls, in full-size temporaries (gather, concatenation, bias add, ReLU, max-pool
//! each read and write every activation) and in candle's per-op thread barriers. Here a
//! tile of groups is gathered, pushed through the whole shared MLP and max-pooled while
//! it sits in cache; tiles run in parallel on rayon, each matmul single-threaded.
//!
//! Outputs equal the graph's up to float rounding (matmul accumulation order); the
//! `fused_matches_graph` tests check that.

use candle_core::{DType, Tensor};
use candle_nn::Linear;
use rayon::prelude::*;

use super::{BatchGrouping, PointNet2, SharedMlp};

/// Rows of one tile: its activations (at most 256 channels) stay in L2.
const TILE_ROWS: usize = 512;

/// One dense layer as plain arrays: `wt` is W^T, (input, output) row-major.
struct Dense {
    wt: Vec<f32>,
    bias: Option<Vec<f32>>,
    input: usize,
    output: usize,
}

impl Dense {
    fn from_linear(l: &Linear) -> candle_core::Result<Self> {
        let (output, input) = l.weight().dims2()?;
        let wt = l
            .weight()
            .to_dtype(DType::F32)?
            .t()?
            .contiguous()?
            .flatten_all()?
            .to_vec1()?;
        let bias = match l.bias() {
            Some(b) => Some(b.to_dtype(DType::F32)?.to_vec1()?),
            None => None,
        };
        Ok(Self {
            wt,
            bias,
            input,
            output,
        })
    }

    /// `out` = x W^T + b (then ReLU), for `rows` rows of `x`.
    fn run(&self, x: &[f32], rows: usize, relu: bool, out: &mut Vec<f32>) {
        assert_eq!(x.len(), rows * self.input, "dense input size");
        assert_eq!(self.wt.len(), self.input * self.output, "dense weight size");
        // Every element is overwritten below: resizing only, no zeroing pass.
        out.resize(rows * self.output, 0.0);
        // The bias goes in first and gemm adds x W^T to it (dst = 1 * dst + 1 * x W^T):
        // one rounding of the same two terms as the graph's matmul-then-add.
        match &self.bias {
            Some(b) => out
                .chunks_exact_mut(self.output)
                .for_each(|r| r.copy_from_slice(b)),
            None => out.fill(0.0),
        }
        if rows > 0 && self.input > 0 && self.output > 0 {
            // SAFETY: the pointers cover exactly rows x input (lhs), input x output (rhs)
            // and rows x output (dst) row-major f32 arrays, checked above; dst does not
            // alias the inputs (it is a distinct &mut Vec).
            unsafe {
                gemm::gemm(
                    rows,
                    self.output,
                    self.input,
                    out.as_mut_ptr(),
                    1,
                    self.output as isize,
                    true,
                    x.as_ptr(),
                    1,
                    self.input as isize,
                    self.wt.as_ptr(),
                    1,
                    self.output as isize,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
        }
        if relu {
            for v in out.iter_mut() {
                *v = v.max(0.0);
            }
        }
    }
}

/// A [`SharedMlp`] as dense layers.
struct Stack {
    layers: Vec<Dense>,
    relu_last: bool,
}

impl Stack {
    fn new(mlp: &SharedMlp) -> candle_core::Result<Self> {
        Ok(Self {
            layers: mlp
                .layers
                .iter()
                .map(Dense::from_linear)
                .collect::<candle_core::Result<_>>()?,
            relu_last: mlp.relu_last,
        })
    }

    fn input(&self) -> usize {
        self.layers.first().map_or(0, |l| l.input)
    }

    fn output(&self) -> usize {
        self.layers.last().map_or(0, |l| l.output)
    }
}

/// Per-thread buffers of one tile.
#[derive(Default)]
struct Scratch {
    input: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// `acc = max(acc, row)` element-wise (finite values; written so that it vectorises).
fn max_into(acc: &mut [f32], row: &[f32]) {
    for (m, v) in acc.iter_mut().zip(row) {
        *m = if *v > *m { *v } else { *m };
    }
}

/// Runs `layers` (ReLU between them) on `groups` groups of `rows` rows each and
/// max-pools every group, the last layer's ReLU folded into the pool when `relu_last`
/// (max_rows(max(v, 0)) is max(max_rows(v), 0) exactly). `fill(group, buf)` writes a
/// group's (rows x cin) input rows into `buf`; with no layers the filled rows themselves
/// are pooled. Returns (groups x output width) row-major.
fn pooled<F>(
    layers: &[Dense],
    cin: usize,
    relu_last: bool,
    groups: usize,
    rows: usize,
    fill: F,
) -> Vec<f32>
where
    F: Fn(usize, &mut [f32]) + Sync,
{
    let cout = layers.last().map_or(cin, |l| l.output);
    let mut out = vec![0f32; groups * cout];
    if groups == 0 || cout == 0 || rows == 0 {
        return out;
    }
    let per_tile = (TILE_ROWS / rows).max(1);
    let n_layers = layers.len();
    let floor = if relu_last { 0.0 } else { f32::NEG_INFINITY };
    out.par_chunks_mut(per_tile * cout)
        .enumerate()
        .for_each_init(Scratch::default, |sc, (t, out_tile)| {
            let g0 = t * per_tile;
            let ng = out_tile.len() / cout;
            let r = ng * rows;
            // `fill` writes every element of its rows: resizing only, no zeroing pass.
            sc.input.resize(r * cin, 0.0);
            for (gi, buf) in sc.input[..r * cin].chunks_exact_mut(rows * cin).enumerate() {
                fill(g0 + gi, buf);
            }
            // Ping-pong between two buffers: each layer reads what the previous wrote.
            let mut cur = std::mem::take(&mut sc.a);
            let mut next = std::mem::take(&mut sc.b);
            for (li, layer) in layers.iter().enumerate() {
                let relu = li + 1 < n_layers;
                if li == 0 {
                    layer.run(&sc.input[..r * cin], r, relu, &mut cur);
                } else {
                    layer.run(&cur, r, relu, &mut next);
                    std::mem::swap(&mut cur, &mut next);
                }
            }
            let result = if n_layers == 0 {
                &sc.input[..r * cin]
            } else {
                &cur[..r * cout]
            };
            for (gi, o) in out_tile.chunks_exact_mut(cout).enumerate() {
                o.fill(floor);
                for row in result[gi * rows * cout..(gi + 1) * rows * cout].chunks_exact(cout) {
                    max_into(o, row);
                }
            }
            sc.a = cur;
            sc.b = next;
        });
    out
}

/// The output of a set-abstraction level: one feature row per (sample, centroid),
/// each distinct row stored once. A row of an object-only group (see
/// [`BatchGrouping`]'s sharing) is the same in every sample and stored once per batch.
struct Rows {
    width: usize,
    data: Vec<f32>,
    /// (M * K): the row of `data` holding each (sample, centroid)'s feature.
    row_of: Vec<u32>,
    /// Per row of `data`: the level-0 position index of its centroid.
    pos: Vec<u32>,
}

impl Rows {
    fn count(&self) -> usize {
        self.pos.len()
    }

    fn row(&self, r: usize) -> &[f32] {
        &self.data[r * self.width..(r + 1) * self.width]
    }
}

/// The groups of a level that are computed: with `object_only`, each centroid's
/// object-only group once (its first occurrence) and every other group per sample;
/// without, all (m x k) groups. Returns the computed groups (indices into m x k) and,
/// for every (sample, centroid), the computed group it reads.
fn distinct_groups(m: usize, k: usize, object_only: Option<&[bool]>) -> (Vec<usize>, Vec<u32>) {
    let Some(only) = object_only else {
        return ((0..m * k).collect(), (0..(m * k) as u32).collect());
    };
    let mut slot = vec![u32::MAX; k];
    let mut groups = Vec::new();
    let mut row_of = Vec::with_capacity(m * k);
    for (gi, &same) in only.iter().enumerate().take(m * k) {
        let c = gi % k;
        if same && slot[c] != u32::MAX {
            row_of.push(slot[c]);
            continue;
        }
        let r = groups.len() as u32;
        if same {
            slot[c] = r;
        }
        groups.push(gi);
        row_of.push(r);
    }
    (groups, row_of)
}

fn shape_error(what: &str, expected: usize, got: usize) -> candle_core::Error {
    candle_core::Error::Msg(format!(
        "fused backbone: {what}: expected {expected}, got {got}"
    ))
}

fn to_f32_vec(t: &Tensor) -> candle_core::Result<Vec<f32>> {
    t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()
}

/// The fused forward pass; arguments and result as in
/// [`PointNet2::forward`](super::PointNet2::forward).
pub(super) fn forward(
    net: &PointNet2,
    g: &BatchGrouping,
    positions: &Tensor,
    sample_features: Option<&Tensor>,
) -> candle_core::Result<Tensor> {
    let m = g.batch;
    let p0 = g.prefix + g.num_points;
    let pos = to_f32_vec(positions)?;
    if pos.len() != m * p0 * 3 {
        return Err(shape_error("positions", m * p0 * 3, pos.len()));
    }
    let (fw, feat) = match sample_features {
        Some(t) => {
            let (rows, c) = t.dims2()?;
            if rows != m {
                return Err(shape_error("sample feature rows", m, rows));
            }
            (c, to_f32_vec(t)?)
        }
        None => (0, Vec::new()),
    };
    let pos = &pos[..];
    let feat = &feat[..];
    // Groups are shared across samples only when no per-sample feature is broadcast
    // into them (those make every group differ).
    let share = fw == 0;

    // Set-abstraction levels: one group per (sample, centroid), max-pooled over its ball.
    let mut prev: Option<Rows> = None;
    for (li, (mlp, idx)) in net.levels.iter().zip(&g.levels).enumerate() {
        let stack = Stack::new(mlp)?;
        let (k, s) = idx.shape;
        let cin = stack.input();
        let extra = match (li, &prev) {
            (0, _) => fw,
            (_, Some(p)) => p.width,
            (_, None) => 0,
        };
        let expected = 3 + usize::from(idx.flag.is_some()) + extra;
        if cin != expected {
            return Err(shape_error("level input width", cin, expected));
        }
        let inv_r = (1.0 / idx.radius as f64) as f32;
        let (groups, row_of) = distinct_groups(m, k, idx.object_only.as_deref().filter(|_| share));
        let data = match (&prev, &idx.features) {
            (Some(p), Some(fi)) => level_from_rows(&stack, idx, fi, p, &groups, pos, inv_r),
            _ => {
                // Level 0: gather the relative coordinates, the prefix flag and the
                // broadcast sample features of every grouped point.
                let fill = |i: usize, buf: &mut [f32]| {
                    let gi = groups[i];
                    let c = idx.centres[gi] as usize * 3;
                    let centre = &pos[c..c + 3];
                    let sample = gi / k;
                    for (j, row) in buf.chunks_exact_mut(cin).enumerate() {
                        let e = gi * s + j;
                        let p = idx.points[e] as usize * 3;
                        for d in 0..3 {
                            row[d] = (pos[p + d] - centre[d]) * inv_r;
                        }
                        let mut o = 3;
                        if let Some(flag) = &idx.flag {
                            row[o] = flag[e];
                            o += 1;
                        }
                        row[o..].copy_from_slice(&feat[sample * fw..(sample + 1) * fw]);
                    }
                };
                pooled(&stack.layers, cin, stack.relu_last, groups.len(), s, fill)
            }
        };
        prev = Some(Rows {
            width: stack.output(),
            data,
            row_of,
            pos: groups.iter().map(|&gi| idx.centres[gi]).collect(),
        });
    }

    // Group-all level: one group per sample over its last-level points.
    let p = g.global_points;
    let stack = Stack::new(&net.global)?;
    let cin = stack.input();
    let with_flag = prev.is_none() && g.prefix > 0;
    let expected = match &prev {
        Some(r) => 3 + r.width,
        None => 3 + usize::from(with_flag) + fw,
    };
    if cin != expected {
        return Err(shape_error("global input width", cin, expected));
    }
    let inv_s = (1.0 / net.config.global_scale as f64) as f32;
    let mut h = match &prev {
        // The shared MLP runs on every distinct last-level row once (a row shared by all
        // samples, once per batch); each sample then max-pools the rows it holds. The
        // per-row outputs are already floored by the folded ReLU, and max-pooling them
        // again is the pool over the sample's rows.
        Some(rows) => {
            let per_row = pooled(
                &stack.layers,
                cin,
                stack.relu_last,
                rows.count(),
                1,
                |r, buf| {
                    let q = rows.pos[r] as usize * 3;
                    for d in 0..3 {
                        buf[d] = pos[q + d] * inv_s;
                    }
                    buf[3..].copy_from_slice(rows.row(r));
                },
            );
            let cout = stack.output();
            let mut out = vec![0f32; m * cout];
            out.par_chunks_mut(cout).enumerate().for_each(|(si, o)| {
                o.fill(f32::NEG_INFINITY);
                for &r in &rows.row_of[si * p..(si + 1) * p] {
                    let r = r as usize;
                    max_into(o, &per_row[r * cout..(r + 1) * cout]);
                }
            });
            out
        }
        None => {
            let prefix = g.prefix;
            pooled(&stack.layers, cin, stack.relu_last, m, p, |si, buf| {
                for (j, row) in buf.chunks_exact_mut(cin).enumerate() {
                    let q = g.global[si * p + j] as usize * 3;
                    for d in 0..3 {
                        row[d] = pos[q + d] * inv_s;
                    }
                    let mut o = 3;
                    if with_flag {
                        row[o] = if j < prefix { 1.0 } else { 0.0 };
                        o += 1;
                    }
                    row[o..].copy_from_slice(&feat[si * fw..(si + 1) * fw]);
                }
            })
        }
    };
    let mut c = stack.output();

    if let Some(fc) = &net.fc {
        let stack = Stack::new(fc)?;
        if stack.input() != c {
            return Err(shape_error("fc input width", stack.input(), c));
        }
        let input = h;
        h = pooled(&stack.layers, c, stack.relu_last, m, 1, |i, buf| {
            buf.copy_from_slice(&input[i * c..(i + 1) * c])
        });
        c = stack.output();
    }
    Tensor::from_vec(h, (m, c), positions.device())
}

/// A level >= 1 over the previous level's rows. Its input row for a grouped point j of
/// centroid c is [(x_j - x_c) / r, f_j], so the first layer is
/// `W_x x_j / r + W_f f_j + b - W_x x_c / r`: the part of point j is computed once per
/// distinct previous row (instead of once per group that holds j, up to nsample times
/// more), and the centroid's part once per group. When the groups hold fewer rows than
/// there are previous rows, the rows are gathered as they are instead.
fn level_from_rows(
    stack: &Stack,
    idx: &super::LevelIndices,
    fi: &[u32],
    prev: &Rows,
    groups: &[usize],
    pos: &[f32],
    inv_r: f32,
) -> Vec<f32> {
    let (_, s) = idx.shape;
    let cin = stack.input();
    let Some(first) = stack.layers.first() else {
        return Vec::new();
    };
    if prev.count() > groups.len() * s {
        let fill = |i: usize, buf: &mut [f32]| {
            let gi = groups[i];
            let c = idx.centres[gi] as usize * 3;
            let centre = &pos[c..c + 3];
            for (j, row) in buf.chunks_exact_mut(cin).enumerate() {
                let e = gi * s + j;
                let p = idx.points[e] as usize * 3;
                for d in 0..3 {
                    row[d] = (pos[p + d] - centre[d]) * inv_r;
                }
                row[3..].copy_from_slice(prev.row(prev.row_of[fi[e] as usize] as usize));
            }
        };
        return pooled(&stack.layers, cin, stack.relu_last, groups.len(), s, fill);
    }
    // W_x x_j / r + W_f f_j + b for every distinct previous row.
    let c1 = first.output;
    let point_part = pooled(
        std::slice::from_ref(first),
        cin,
        false,
        prev.count(),
        1,
        |r, buf| {
            let q = prev.pos[r] as usize * 3;
            for d in 0..3 {
                buf[d] = pos[q + d] * inv_r;
            }
            buf[3..].copy_from_slice(prev.row(r));
        },
    );
    let more = stack.layers.len() > 1;
    let act = |x: f32| if more && x < 0.0 { 0.0 } else { x };
    let point_row = |e: usize| {
        let r = prev.row_of[fi[e] as usize] as usize;
        &point_part[r * c1..(r + 1) * c1]
    };
    let fill = |i: usize, buf: &mut [f32]| {
        let gi = groups[i];
        let c = idx.centres[gi] as usize * 3;
        let xc = [pos[c] * inv_r, pos[c + 1] * inv_r, pos[c + 2] * inv_r];
        // The centroid's part W_x x_c / r waits in the first row, which is filled last.
        let (head, tail) = buf.split_at_mut(c1);
        let wt = &first.wt;
        for (o, v) in head.iter_mut().enumerate() {
            *v = wt[o] * xc[0] + wt[c1 + o] * xc[1] + wt[2 * c1 + o] * xc[2];
        }
        for (j, row) in tail.chunks_exact_mut(c1).enumerate() {
            for ((v, a), b) in row.iter_mut().zip(point_row(gi * s + j + 1)).zip(&*head) {
                *v = act(a - b);
            }
        }
        for (v, a) in head.iter_mut().zip(point_row(gi * s)) {
            *v = act(a - *v);
        }
    };
    pooled(
        &stack.layers[1..],
        c1,
        stack.relu_last,
        groups.len(),
        s,
        fill,
    )
}
