//! Losses: the control-point reconstruction loss (Eq. 4-5), the KL term, and BCE.

use candle_core::{Device, Tensor};

/// (M, 3, 3) transposed rotation matrices R^T of unit quaternions (M, 4) [w, x, y, z].
pub fn rotation_transposed(q: &Tensor) -> candle_core::Result<Tensor> {
    let m = q.dim(0)?;
    let c = |i: usize| q.narrow(1, i, 1);
    let (w, x, y, z) = (c(0)?, c(1)?, c(2)?, c(3)?);
    let two = |a: &Tensor, b: &Tensor| (a * b).and_then(|t| t * 2.0);
    let (xx, yy, zz) = (two(&x, &x)?, two(&y, &y)?, two(&z, &z)?);
    let (xy, xz, yz) = (two(&x, &y)?, two(&x, &z)?, two(&y, &z)?);
    let (wx, wy, wz) = (two(&w, &x)?, two(&w, &y)?, two(&w, &z)?);
    let one_minus = |a: &Tensor, b: &Tensor| (a + b).and_then(|s| s.affine(-1.0, 1.0));
    let r00 = one_minus(&yy, &zz)?;
    let r11 = one_minus(&xx, &zz)?;
    let r22 = one_minus(&xx, &yy)?;
    let r01 = (&xy - &wz)?;
    let r10 = (&xy + &wz)?;
    let r02 = (&xz + &wy)?;
    let r20 = (&xz - &wy)?;
    let r12 = (&yz - &wx)?;
    let r21 = (&yz + &wx)?;
    // Row j of R^T is column j of R.
    Tensor::cat(&[&r00, &r10, &r20, &r01, &r11, &r21, &r02, &r12, &r22], 1)?.reshape((m, 3, 3))
}

/// h(g) for a batch: (M, 6, 3) control points of grasps (q (M, 4), t (M, 3)).
pub fn control_points_tensor(
    q: &Tensor,
    t: &Tensor,
    local: &[[f64; 3]; 6],
) -> candle_core::Result<Tensor> {
    let m = q.dim(0)?;
    let cp = local_points(local, q.device())?;
    let rt = rotation_transposed(q)?;
    let rotated = cp.broadcast_left(m)?.contiguous()?.matmul(&rt)?;
    rotated.broadcast_add(&t.unsqueeze(1)?)
}

fn local_points(local: &[[f64; 3]; 6], device: &Device) -> candle_core::Result<Tensor> {
    let v: Vec<f32> = local
        .iter()
        .flat_map(|p| p.iter().map(|&c| c as f32))
        .collect();
    Tensor::from_vec(v, (6, 3), device)
}

/// Eq. 5 per sample: the L1 distance of the 6 control points (summed over xyz, mean
/// over the points), the minimum over the target and its finger-swapped twin, since
/// a parallel-jaw grasp and its swap are the same grasp. Returns (M,).
pub fn control_point_l1(
    pred: &Tensor,
    target: &Tensor,
    target_swapped: &Tensor,
) -> candle_core::Result<Tensor> {
    let a = (pred - target)?.abs()?.sum(2)?.mean(1)?;
    let b = (pred - target_swapped)?.abs()?.sum(2)?.mean(1)?;
    a.minimum(&b)
}

/// KL(N(mu, exp(logvar)) || N(0, I)) per sample, summed over the latent. Returns (M,).
pub fn kl_divergence(mu: &Tensor, logvar: &Tensor) -> candle_core::Result<Tensor> {
    let t = ((logvar.exp()? + mu.sqr()?)? - logvar)?;
    ((t - 1.0)? * 0.5)?.sum(1)
}

/// Binary cross-entropy with logits, mean over the batch (numerically stable form).
pub fn bce_with_logits(logits: &Tensor, labels: &Tensor) -> candle_core::Result<Tensor> {
    let pos = logits.relu()?;
    let log1p = (logits.abs()?.neg()?.exp()? + 1.0)?.log()?;
    ((pos - (logits * labels)?)? + log1p)?.mean_all()
}
