//! lierl: an experiment orchestrator for reinforcement learning with Lie group orientations.
//!
//! The library holds the grid files (`grid`), job identity (`job`, its closed name sets from `choices`) and the job file's schema
//! (`schema`), the results store (`store`),
//! where jobs run (`backend`: local and Slurm, with the progress display), what a sweep's jobs are
//! doing (`status`), cost estimates (`estimate`) and the report (`report`); the `lierl` binary is
//! a thin command line on top.

pub mod backend;
mod choices;
pub mod estimate;
pub mod grid;
pub mod job;
pub mod report;
pub mod schema;
pub mod status;
pub mod store;
