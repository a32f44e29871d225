//! lierl: an experiment orchestrator for reinforcement learning with Lie group orientations.
//!
//! The library holds the grid files (`grid`), job identity (`job`), the results store (`store`),
//! the local scheduler (`scheduler`) with its progress display (`progress`), and the report
//! (`report`); the `lierl` binary is a thin command line on top.

pub mod estimate;
pub mod grid;
pub mod job;
pub mod progress;
pub mod report;
pub mod repr;
pub mod scheduler;
pub mod slurm;
pub mod status;
pub mod store;
