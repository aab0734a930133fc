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

/// Runs `stack` on `groups` groups of `rows` rows each and max-pools every group:
/// `fill(group, buf)` writes a group's (rows x stack.input()) input rows into `buf`.
/// Returns (groups x stack.output()) row-major.
fn pooled<F>(stack: &Stack, groups: usize, rows: usize, fill: F) -> Vec<f32>
where
    F: Fn(usize, &mut [f32]) + Sync,
{
    let cin = stack.input();
    let cout = stack.output();
    let mut out = vec![0f32; groups * cout];
    if groups == 0 || cout == 0 || stack.layers.is_empty() {
        return out;
    }
    let per_tile = (TILE_ROWS / rows.max(1)).max(1);
    let n_layers = stack.layers.len();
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
            // The last layer's ReLU is folded into the max-pool: max_rows(max(v, 0)) is
            // max(max_rows(v), 0) exactly.
            let mut cur = std::mem::take(&mut sc.a);
            let mut next = std::mem::take(&mut sc.b);
            for (li, layer) in stack.layers.iter().enumerate() {
                let relu = li + 1 < n_layers;
                if li == 0 {
                    layer.run(&sc.input[..r * cin], r, relu, &mut cur);
                } else {
                    layer.run(&cur, r, relu, &mut next);
                    std::mem::swap(&mut cur, &mut next);
                }
            }
            let floor = if stack.relu_last {
                0.0
            } else {
                f32::NEG_INFINITY
            };
            for (gi, o) in out_tile.chunks_exact_mut(cout).enumerate() {
                o.fill(floor);
                for row in cur[gi * rows * cout..(gi + 1) * rows * cout].chunks_exact(cout) {
                    for (m, v) in o.iter_mut().zip(row) {
                        *m = m.max(*v);
                    }
                }
            }
            sc.a = cur;
            sc.b = next;
        });
    out
}

/// [`pooled`] over the (m x k) groups of a level where `object_only[group]` marks groups
/// whose input is the same in every sample: each such centroid is computed once (from
/// the first sample where it is object-only) and copied, the others per sample.
fn pooled_deduplicated<F>(
    stack: &Stack,
    m: usize,
    k: usize,
    rows: usize,
    object_only: &[bool],
    fill: F,
) -> Vec<f32>
where
    F: Fn(usize, &mut [f32]) + Sync,
{
    let cout = stack.output();
    let mut shared_slot = vec![usize::MAX; k];
    let mut shared_groups = Vec::new();
    let mut own_groups = Vec::new();
    for (gi, &same) in object_only.iter().enumerate().take(m * k) {
        if same {
            let c = gi % k;
            if shared_slot[c] == usize::MAX {
                shared_slot[c] = shared_groups.len();
                shared_groups.push(gi);
            }
        } else {
            own_groups.push(gi);
        }
    }
    let shared = pooled(stack, shared_groups.len(), rows, |i, buf| {
        fill(shared_groups[i], buf)
    });
    let own = pooled(stack, own_groups.len(), rows, |i, buf| {
        fill(own_groups[i], buf)
    });
    let mut out = vec![0f32; m * k * cout];
    let mut own_rows = own.chunks_exact(cout);
    for (gi, o) in out.chunks_exact_mut(cout).enumerate() {
        let src = if object_only[gi] {
            let slot = shared_slot[gi % k];
            &shared[slot * cout..(slot + 1) * cout]
        } else {
            own_rows.next().expect("one computed row per own group")
        };
        o.copy_from_slice(src);
    }
    out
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

    // Set-abstraction levels: one group per (sample, centroid), max-pooled over its ball.
    let mut prev: Option<(Vec<f32>, usize)> = None;
    for (li, (mlp, idx)) in net.levels.iter().zip(&g.levels).enumerate() {
        let stack = Stack::new(mlp)?;
        let (k, s) = idx.shape;
        let cin = stack.input();
        let extra = match (li, &prev) {
            (0, _) => fw,
            (_, Some((_, c))) => *c,
            (_, None) => 0,
        };
        let expected = 3 + usize::from(idx.flag.is_some()) + extra;
        if cin != expected {
            return Err(shape_error("level input width", cin, expected));
        }
        let inv_r = (1.0 / idx.radius as f64) as f32;
        let prev_feats = prev.as_ref().map(|(v, c)| (&v[..], *c));
        let fill = |gi: usize, buf: &mut [f32]| {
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
                if li == 0 {
                    row[o..].copy_from_slice(&feat[sample * fw..(sample + 1) * fw]);
                } else if let (Some((pf, pc)), Some(fi)) = (prev_feats, &idx.features) {
                    let r = fi[e] as usize * pc;
                    row[o..].copy_from_slice(&pf[r..r + pc]);
                }
            }
        };
        let out = match idx.object_only.as_deref() {
            // Broadcast per-sample features make every group differ.
            Some(object_only) if fw == 0 => pooled_deduplicated(&stack, m, k, s, object_only, fill),
            _ => pooled(&stack, m * k, s, fill),
        };
        prev = Some((out, stack.output()));
    }

    // Group-all level: one group per sample over its last-level points.
    let p = g.global_points;
    let stack = Stack::new(&net.global)?;
    let cin = stack.input();
    let with_flag = prev.is_none() && g.prefix > 0;
    let expected = match &prev {
        Some((_, c)) => 3 + c,
        None => 3 + usize::from(with_flag) + fw,
    };
    if cin != expected {
        return Err(shape_error("global input width", cin, expected));
    }
    let inv_s = (1.0 / net.config.global_scale as f64) as f32;
    let prev_feats = prev.as_ref().map(|(v, c)| (&v[..], *c));
    let prefix = g.prefix;
    let mut h = pooled(&stack, m, p, |si, buf| {
        for (j, row) in buf.chunks_exact_mut(cin).enumerate() {
            let e = si * p + j;
            let q = g.global[e] as usize * 3;
            for d in 0..3 {
                row[d] = pos[q + d] * inv_s;
            }
            match prev_feats {
                Some((pf, pc)) => row[3..].copy_from_slice(&pf[e * pc..(e + 1) * pc]),
                None => {
                    let mut o = 3;
                    if with_flag {
                        row[o] = if j < prefix { 1.0 } else { 0.0 };
                        o += 1;
                    }
                    row[o..].copy_from_slice(&feat[si * fw..(si + 1) * fw]);
                }
            }
        }
    });
    let mut c = stack.output();

    if let Some(fc) = &net.fc {
        let stack = Stack::new(fc)?;
        if stack.input() != c {
            return Err(shape_error("fc input width", stack.input(), c));
        }
        let input = h;
        h = pooled(&stack, m, 1, |i, buf| {
            buf.copy_from_slice(&input[i * c..(i + 1) * c])
        });
        c = stack.output();
    }
    Tensor::from_vec(h, (m, c), positions.device())
}
