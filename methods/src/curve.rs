//! The success-over-coverage curve and its area (6-DoF GraspNet, GoNet, CAPGrasp VI-A).
//!
//! Generated grasps are sorted by score, best first. Walking down the list, after the
//! k best grasps: success rate = successes among them / k, coverage = fraction of the
//! ground-truth grasps covered by at least one of them. The curve plots success rate
//! (y) against coverage (x); its area is the trapezoid rule over the walked points,
//! starting at coverage 0 with the first grasp's success rate. Coverage never
//! decreases along the walk, so the area is at most the final coverage.

use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CurvePoint {
    pub coverage: f64,
    pub success_rate: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SuccessCoverageCurve {
    pub points: Vec<CurvePoint>,
    pub auc: f64,
}

/// One generated grasp as the curve sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoredOutcome {
    pub score: f64,
    pub success: bool,
    /// Indices of the ground-truth grasps this grasp covers.
    pub covers: Vec<usize>,
}

impl SuccessCoverageCurve {
    /// `ground_truth_count` is the number of ground-truth grasps coverage is measured
    /// against. Ties in score keep their input order (stable sort), so results are
    /// deterministic. An empty input or no ground truth gives an empty curve, AUC 0.
    pub fn compute(outcomes: &[ScoredOutcome], ground_truth_count: usize) -> Self {
        if outcomes.is_empty() || ground_truth_count == 0 {
            return Self {
                points: Vec::new(),
                auc: 0.0,
            };
        }
        let mut order: Vec<usize> = (0..outcomes.len()).collect();
        order.sort_by(|&a, &b| outcomes[b].score.total_cmp(&outcomes[a].score));
        let mut covered = vec![false; ground_truth_count];
        let (mut n_covered, mut successes) = (0usize, 0usize);
        let mut points = Vec::with_capacity(outcomes.len());
        for (k, &i) in order.iter().enumerate() {
            let o = &outcomes[i];
            successes += o.success as usize;
            for &t in &o.covers {
                if t < ground_truth_count && !covered[t] {
                    covered[t] = true;
                    n_covered += 1;
                }
            }
            points.push(CurvePoint {
                coverage: n_covered as f64 / ground_truth_count as f64,
                success_rate: successes as f64 / (k + 1) as f64,
            });
        }
        let mut auc = 0.0;
        let mut prev = CurvePoint {
            coverage: 0.0,
            success_rate: points[0].success_rate,
        };
        for p in &points {
            auc += (p.coverage - prev.coverage) * (p.success_rate + prev.success_rate) / 2.0;
            prev = *p;
        }
        Self { points, auc }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(score: f64, success: bool, covers: &[usize]) -> ScoredOutcome {
        ScoredOutcome {
            score,
            success,
            covers: covers.to_vec(),
        }
    }

    #[test]
    fn hand_computed_case() {
        // Sorted: 0.9 (ok, covers gt0), 0.5 (fail, covers gt1), 0.1 (ok, covers nothing new).
        let c = SuccessCoverageCurve::compute(
            &[o(0.1, true, &[0]), o(0.9, true, &[0]), o(0.5, false, &[1])],
            4,
        );
        let pts: Vec<(f64, f64)> = c
            .points
            .iter()
            .map(|p| (p.coverage, p.success_rate))
            .collect();
        assert_eq!(pts, vec![(0.25, 1.0), (0.5, 0.5), (0.5, 2.0 / 3.0)]);
        // (0 -> 0.25) at 1.0 = 0.25, (0.25 -> 0.5) mean(1, 0.5) = 0.1875, last step has no width.
        assert!((c.auc - 0.4375).abs() < 1e-12);
    }

    #[test]
    fn perfect_sampler_has_auc_one() {
        let outs: Vec<_> = (0..10)
            .map(|i| o(1.0 - i as f64 * 0.01, true, &[i]))
            .collect();
        let c = SuccessCoverageCurve::compute(&outs, 10);
        assert!((c.auc - 1.0).abs() < 1e-12);
    }

    #[test]
    fn empty_inputs() {
        assert_eq!(SuccessCoverageCurve::compute(&[], 3).auc, 0.0);
        assert_eq!(
            SuccessCoverageCurve::compute(&[o(1.0, true, &[0])], 0).auc,
            0.0
        );
    }
}
