//! Typed errors of the simulation crate.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum SimError {
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    #[error("invalid grasp {index}: {reason}")]
    InvalidGrasp { index: usize, reason: String },
    #[error("invalid evaluation config: {0}")]
    InvalidConfig(String),
    #[error("cannot read ACRONYM file {path}: {reason}")]
    Acronym { path: String, reason: String },
    #[error("cannot write ACRONYM file {path}: {reason}")]
    AcronymWrite { path: String, reason: String },
    #[error("cannot read grasp file {path}: {reason}")]
    GraspFile { path: String, reason: String },
    #[error("the grasp list ({grasps}) and the label list ({labels}) differ in length")]
    LabelCount { grasps: usize, labels: usize },
}
