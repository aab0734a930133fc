//! From stored units to the paper's tables and curves.
//!
//! Per method and alpha (Table I) the success-over-coverage curve is pooled over every
//! object and sector, as 6-DoF GraspNet pools its test set: all generated grasps are
//! sorted by score, and coverage is the fraction of all (object, sector) ground-truth
//! grasps covered so far, where a grasp can only cover ground truth of its own object
//! and sector. The AUC of that curve is the table's AUC. The kept ratio is the mean of
//! the units' kept ratios; the success rate is successes over generated grasps.

use std::collections::HashMap;

use serde::Serialize;

use crate::curve::{CurvePoint, ScoredOutcome, SuccessCoverageCurve};
use crate::spread::GraspSpread;

use super::record::UnitRecord;

/// Points kept per stored or printed curve.
pub const CURVE_POINTS: usize = 101;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MethodAlphaRow {
    pub method: String,
    pub alpha_deg: f64,
    pub units: usize,
    pub grasps: usize,
    pub successes: usize,
    pub success_rate: Option<f64>,
    pub kept_ratio: Option<f64>,
    /// AUC of the pooled curve; `None` when no unit had ground truth.
    pub auc: Option<f64>,
    pub ground_truth: usize,
    pub covered: usize,
    /// Success rate of each unit's [`TOP_K`] best-scored grasps, pooled over the units
    /// (the paper's and issue's "top-10 scored grasps" figure).
    pub top_k_success_rate: Option<f64>,
    /// Mean over the units (those that measured it) of their grasps' spread.
    pub spread: Option<GraspSpread>,
    /// Mean wall time of one sampling call, ms.
    pub sample_ms: f64,
}

/// Mean spread over the units that measured one.
fn mean_spread(units: &[&UnitRecord]) -> Option<GraspSpread> {
    let spreads: Vec<GraspSpread> = units.iter().filter_map(|u| u.spread).collect();
    let n = spreads.len() as f64;
    (!spreads.is_empty()).then(|| GraspSpread {
        position_m: spreads.iter().map(|s| s.position_m).sum::<f64>() / n,
        approach_deg: spreads.iter().map(|s| s.approach_deg).sum::<f64>() / n,
    })
}

/// Best-scored grasps per unit counted by [`MethodAlphaRow::top_k_success_rate`].
pub const TOP_K: usize = 10;

/// Successes and count among each unit's `k` best-scored grasps, summed over units.
fn top_k_success(units: &[&UnitRecord], k: usize) -> Option<f64> {
    let (mut successes, mut count) = (0usize, 0usize);
    for unit in units {
        let mut scored: Vec<(f32, bool)> =
            unit.outcomes.iter().map(|o| (o.score, o.success)).collect();
        // Stable sort: equal scores keep the method's order.
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, success) in scored.into_iter().take(k) {
            successes += usize::from(success);
            count += 1;
        }
    }
    (count > 0).then(|| successes as f64 / count as f64)
}

/// Table II-like: one object and method over every alpha and sector.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectMethodRow {
    pub object: String,
    pub method: String,
    pub grasps: usize,
    pub successes: usize,
    pub success_rate: Option<f64>,
    pub kept_ratio: Option<f64>,
    /// Mean over alphas of the object's pooled (over sectors) AUC.
    pub auc: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurveSummary {
    pub method: String,
    pub alpha_deg: f64,
    pub auc: f64,
    /// At most [`CURVE_POINTS`] points of the pooled curve, evenly spaced along the walk.
    pub points: Vec<CurvePoint>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    pub table: Vec<MethodAlphaRow>,
    pub per_object: Vec<ObjectMethodRow>,
    pub curves: Vec<CurveSummary>,
}

/// Aggregates `records` in the order of `methods` and `alphas_deg` (rows without units
/// are left out). The result does not depend on the order of `records`.
pub fn aggregate(records: &[UnitRecord], methods: &[String], alphas_deg: &[f64]) -> Summary {
    let mut sorted: Vec<&UnitRecord> = records.iter().collect();
    sorted.sort_by(|a, b| {
        (&a.object, &a.method, a.alpha_deg.to_bits(), a.sector).cmp(&(
            &b.object,
            &b.method,
            b.alpha_deg.to_bits(),
            b.sector,
        ))
    });
    let mut summary = Summary::default();
    for method in methods {
        for &alpha in alphas_deg {
            let units: Vec<&UnitRecord> = sorted
                .iter()
                .copied()
                .filter(|r| &r.method == method && r.alpha_deg == alpha)
                .collect();
            if units.is_empty() {
                continue;
            }
            let curve = pooled_curve(&units);
            let ground_truth = units.iter().map(|r| r.ground_truth).sum::<usize>();
            let totals = Totals::of(&units);
            summary.table.push(MethodAlphaRow {
                method: method.clone(),
                alpha_deg: alpha,
                units: units.len(),
                grasps: totals.grasps,
                successes: totals.successes,
                success_rate: totals.success_rate(),
                kept_ratio: totals.kept_ratio(),
                auc: (ground_truth > 0).then_some(curve.auc),
                ground_truth,
                covered: units.iter().map(|r| r.covered).sum(),
                top_k_success_rate: top_k_success(&units, TOP_K),
                spread: mean_spread(&units),
                sample_ms: units.iter().map(|r| r.sample_ms).sum::<f64>() / units.len() as f64,
            });
            summary.curves.push(CurveSummary {
                method: method.clone(),
                alpha_deg: alpha,
                auc: curve.auc,
                points: thin(&curve.points, CURVE_POINTS),
            });
        }
    }
    let mut objects: Vec<&str> = sorted.iter().map(|r| r.object.as_str()).collect();
    objects.dedup();
    for object in objects {
        for method in methods {
            let units: Vec<&UnitRecord> = sorted
                .iter()
                .copied()
                .filter(|r| r.object == object && &r.method == method)
                .collect();
            if units.is_empty() {
                continue;
            }
            let totals = Totals::of(&units);
            let aucs: Vec<f64> = alphas_deg
                .iter()
                .filter_map(|&a| {
                    let at: Vec<&UnitRecord> =
                        units.iter().copied().filter(|r| r.alpha_deg == a).collect();
                    let gt: usize = at.iter().map(|r| r.ground_truth).sum();
                    (gt > 0).then(|| pooled_curve(&at).auc)
                })
                .collect();
            summary.per_object.push(ObjectMethodRow {
                object: object.to_string(),
                method: method.clone(),
                grasps: totals.grasps,
                successes: totals.successes,
                success_rate: totals.success_rate(),
                kept_ratio: totals.kept_ratio(),
                auc: (!aucs.is_empty()).then(|| aucs.iter().sum::<f64>() / aucs.len() as f64),
            });
        }
    }
    summary
}

struct Totals {
    grasps: usize,
    successes: usize,
    kept: Vec<f64>,
}

impl Totals {
    fn of(units: &[&UnitRecord]) -> Self {
        Self {
            grasps: units.iter().map(|r| r.grasps).sum(),
            successes: units.iter().map(|r| r.successes).sum(),
            kept: units.iter().filter_map(|r| r.kept_ratio).collect(),
        }
    }

    fn success_rate(&self) -> Option<f64> {
        (self.grasps > 0).then(|| self.successes as f64 / self.grasps as f64)
    }

    fn kept_ratio(&self) -> Option<f64> {
        (!self.kept.is_empty()).then(|| self.kept.iter().sum::<f64>() / self.kept.len() as f64)
    }
}

/// One curve over several units: ground-truth grasps are identified by (object, index),
/// the denominator is the sum of the units' ground truth.
pub fn pooled_curve(units: &[&UnitRecord]) -> SuccessCoverageCurve {
    let mut ids: HashMap<(&str, u32), usize> = HashMap::new();
    let mut scored = Vec::new();
    for r in units {
        for o in &r.outcomes {
            let covers = o
                .covers
                .iter()
                .map(|&t| {
                    let next = ids.len();
                    *ids.entry((r.object.as_str(), t)).or_insert(next)
                })
                .collect();
            scored.push(ScoredOutcome {
                score: o.score as f64,
                success: o.success,
                covers,
            });
        }
    }
    let ground_truth = units.iter().map(|r| r.ground_truth).sum();
    SuccessCoverageCurve::compute(&scored, ground_truth)
}

/// At most `max` points, evenly spaced by index, always keeping the first and the last.
fn thin(points: &[CurvePoint], max: usize) -> Vec<CurvePoint> {
    if points.len() <= max || max < 2 {
        return points.to_vec();
    }
    (0..max)
        .map(|i| points[(i * (points.len() - 1) + (max - 1) / 2) / (max - 1)])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::record::GraspOutcome;
    use std::collections::BTreeMap;

    fn unit(object: &str, sector: usize, gt: usize, outs: &[(f32, bool, &[u32])]) -> UnitRecord {
        let outcomes: Vec<GraspOutcome> = outs
            .iter()
            .map(|(score, success, covers)| GraspOutcome {
                score: *score,
                success: *success,
                in_cone: true,
                covers: covers.to_vec(),
                physics_decided: None,
            })
            .collect();
        UnitRecord {
            object: object.into(),
            method: "m".into(),
            alpha_deg: 30.0,
            sector,
            seed: 0,
            requested: outs.len(),
            grasps: outs.len(),
            successes: outs.iter().filter(|o| o.1).count(),
            ground_truth: gt,
            covered: 0,
            kept_ratio: Some(1.0),
            success_rate: None,
            auc: None,
            sample_ms: 1.0,
            eval_ms: 1.0,
            verdicts: BTreeMap::new(),
            spread: Some(GraspSpread {
                position_m: 0.01 * sector as f64,
                approach_deg: 5.0,
            }),
            outcomes,
        }
    }

    #[test]
    fn spread_is_the_mean_over_units() {
        let a = unit("o", 1, 0, &[(1.0, true, &[])]);
        let mut b = unit("o", 3, 0, &[(1.0, true, &[])]);
        let mut none = unit("o", 5, 0, &[(1.0, true, &[])]);
        none.spread = None;
        b.spread.as_mut().unwrap().approach_deg = 15.0;
        let s = aggregate(&[a, b, none], &["m".into()], &[30.0]);
        let spread = s.table[0].spread.unwrap();
        assert!((spread.position_m - 0.02).abs() < 1e-12, "{spread:?}");
        assert!((spread.approach_deg - 10.0).abs() < 1e-12, "{spread:?}");
    }

    #[test]
    fn pooled_curve_keeps_objects_apart() {
        // Two objects each with ground truth index 0: they are different grasps.
        // Sorted: a/0.9 ok covers (a,0); b/0.8 fail covers (b,0); a/0.1 fail covers (a,0).
        let a = unit("a", 0, 2, &[(0.9, true, &[0]), (0.1, false, &[0])]);
        let b = unit("b", 0, 2, &[(0.8, false, &[0])]);
        let c = pooled_curve(&[&a, &b]);
        let pts: Vec<(f64, f64)> = c
            .points
            .iter()
            .map(|p| (p.coverage, p.success_rate))
            .collect();
        assert_eq!(pts, vec![(0.25, 1.0), (0.5, 0.5), (0.5, 1.0 / 3.0)]);
        assert!((c.auc - (0.25 + 0.25 * 0.75)).abs() < 1e-12);
    }

    #[test]
    fn top_k_counts_each_units_best_scored_grasps() {
        // Unit a: 12 grasps, the 10 best are 6 successes (scores given out of order);
        // unit b: 2 grasps, 1 success. Pooled: 7 of 12.
        let mut outs: Vec<(f32, bool, &[u32])> =
            (0..10).map(|i| (1.0 + i as f32, i < 6, &[][..])).collect();
        outs.push((0.5, true, &[]));
        outs.push((0.1, true, &[]));
        outs.reverse();
        let a = unit("a", 0, 0, &outs);
        let b = unit("b", 0, 0, &[(0.3, false, &[]), (0.9, true, &[])]);
        let rate = top_k_success(&[&a, &b], TOP_K).unwrap();
        assert!((rate - 7.0 / 12.0).abs() < 1e-12, "{rate}");
        assert_eq!(top_k_success(&[], TOP_K), None);
    }

    #[test]
    fn aggregation_is_independent_of_record_order() {
        let a = unit("a", 0, 2, &[(0.9, true, &[0]), (0.5, true, &[1])]);
        let b = unit("b", 1, 3, &[(0.7, false, &[2]), (0.5, true, &[])]);
        let m = ["m".to_string()];
        let s1 = aggregate(&[a.clone(), b.clone()], &m, &[30.0]);
        let s2 = aggregate(&[b, a], &m, &[30.0]);
        assert_eq!(s1, s2);
        assert_eq!(s1.table[0].grasps, 4);
        assert_eq!(s1.table[0].success_rate, Some(0.75));
        assert_eq!(s1.per_object.len(), 2);
    }

    #[test]
    fn thinning_keeps_the_ends() {
        let pts: Vec<CurvePoint> = (0..1000)
            .map(|i| CurvePoint {
                coverage: i as f64,
                success_rate: 0.0,
            })
            .collect();
        let t = thin(&pts, 101);
        assert_eq!(t.len(), 101);
        assert_eq!(t[0].coverage, 0.0);
        assert_eq!(t[100].coverage, 999.0);
    }
}
