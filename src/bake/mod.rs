//! The training-data baker (`baker`) and its procedural shape generator (`procedural`).

pub mod baker;
pub mod dataset;
pub mod procedural;
pub mod reach;
