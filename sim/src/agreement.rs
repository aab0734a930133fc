//! Agreement of predicted successes with reference labels (e.g. ACRONYM's FleX).

use serde::{Deserialize, Serialize};

use capgrasp_models::task::Task;

use crate::acronym::AcronymGrasps;
use crate::config::EvalConfig;
use crate::error::SimError;
use crate::evaluate::{EvalError, Outcome, try_evaluate};
use crate::mesh::ObjectMesh;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    pub true_positive: usize,
    pub false_positive: usize,
    pub true_negative: usize,
    pub false_negative: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    pub confusion: Confusion,
    pub accuracy: f64,
    /// Of the predicted successes, the fraction labelled successful (1 if none predicted).
    pub precision: f64,
    /// Of the labelled successes, the fraction predicted (1 if none labelled).
    pub recall: f64,
}

impl Agreement {
    pub fn new(predicted: &[bool], labels: &[bool]) -> Result<Self, SimError> {
        if predicted.len() != labels.len() {
            return Err(SimError::LabelCount {
                grasps: predicted.len(),
                labels: labels.len(),
            });
        }
        let mut c = Confusion::default();
        for (&p, &l) in predicted.iter().zip(labels) {
            match (p, l) {
                (true, true) => c.true_positive += 1,
                (true, false) => c.false_positive += 1,
                (false, false) => c.true_negative += 1,
                (false, true) => c.false_negative += 1,
            }
        }
        let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
        Ok(Self {
            confusion: c,
            accuracy: ratio(c.true_positive + c.true_negative, labels.len()),
            precision: ratio(c.true_positive, c.true_positive + c.false_positive),
            recall: ratio(c.true_positive, c.true_positive + c.false_negative),
        })
    }
}

/// Agreement of each stage and of their combination with the labels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageAgreement {
    /// The analytic stage alone (force closure at the configured friction).
    pub analytic: Agreement,
    /// Physics alone: held, with collisions and empty closings counted as failures
    /// (absent when physics did not run).
    pub physics: Option<Agreement>,
    /// The outcome's own `success` (analytic gate then physics, per the config).
    pub combined: Agreement,
}

impl StageAgreement {
    pub fn new(outcomes: &[Outcome], labels: &[bool]) -> Result<Self, SimError> {
        let analytic: Vec<bool> = outcomes.iter().map(|o| o.analytic_success).collect();
        let combined: Vec<bool> = outcomes.iter().map(|o| o.success).collect();
        let ran = outcomes.iter().any(|o| o.physics_success.is_some());
        let physics = if ran {
            let p: Vec<bool> = outcomes
                .iter()
                .map(|o| o.physics_success.unwrap_or(false))
                .collect();
            Some(Agreement::new(&p, labels)?)
        } else {
            None
        };
        Ok(Self {
            analytic: Agreement::new(&analytic, labels)?,
            physics,
            combined: Agreement::new(&combined, labels)?,
        })
    }
}

/// Evaluates an ACRONYM grasp file's grasps on its object and compares with its FleX
/// labels. To report every stage, `physics` is run as `both` with physics for every
/// grasp that closes on the object; `analytic` stays analytic only; the combined
/// outcome follows the config (`physics_needs_friction`).
pub fn acronym_agreement(
    object: &ObjectMesh,
    data: &AcronymGrasps,
    config: &EvalConfig,
    task: &dyn Task,
) -> Result<(Vec<Outcome>, StageAgreement), EvalError> {
    let labels = data.labels.as_ref().ok_or_else(|| SimError::Acronym {
        path: data.object_file.clone().unwrap_or_default(),
        reason: "the file has no grasps/qualities/flex/object_in_gripper labels".into(),
    })?;
    let mut cfg = config.clone();
    if cfg.stage == crate::config::Stage::Physics {
        cfg.stage = crate::config::Stage::Both;
    }
    cfg.physics_needs_friction = false;
    let mut outcomes = try_evaluate(object, None, &data.grasps, &cfg, task)?;
    // Physics ran for every grasp that closes on the object (to report the stage);
    // where the config gates physics on the friction test, the combined outcome is
    // the analytic failure, as `evaluate` would have decided it.
    if config.stage == crate::config::Stage::Both && config.physics_needs_friction {
        for o in outcomes.iter_mut().filter(|o| !o.analytic_success) {
            if o.physics_success.is_some() {
                o.success = false;
                o.decided_by = crate::evaluate::DecidedBy::Analytic;
                o.verdict = crate::evaluate::Verdict::NoForceClosure;
            }
        }
    }
    let agreement = StageAgreement::new(&outcomes, labels)?;
    Ok((outcomes, agreement))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confusion_counts() {
        let a = Agreement::new(&[true, true, false, false], &[true, false, false, true]).unwrap();
        assert_eq!(a.confusion.true_positive, 1);
        assert_eq!(a.confusion.false_positive, 1);
        assert_eq!(a.confusion.true_negative, 1);
        assert_eq!(a.confusion.false_negative, 1);
        assert_eq!(a.accuracy, 0.5);
        assert!(Agreement::new(&[true], &[]).is_err());
    }
}
