//! lierl: an experiment orchestrator for reinforcement learning with Lie group orientations.
//!
//! The library holds the grid files (`grid`), job identity (`job`, its closed name sets from `choices`) and the job file's schema
//! (`schema`), the results store (`store`),
//! where jobs run (`backend`: local and Slurm, with the progress display), what a sweep's jobs are
//! doing (`status`), cost estimates (`estimate`) and the report (`report`); the `lierl` binary is
//! a thin command line on top.

/// `println!` that does not panic when stdout is closed (`lierl status | head -1`): the rest of the
/// output is dropped and the command goes on, so a closed pipe never stops a running sweep.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stdout(), $($arg)*);
    }};
}

/// `print!` that does not panic when stdout is closed (see [`outln!`]).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::write!(::std::io::stdout(), $($arg)*);
    }};
}

/// `eprintln!` that does not panic when stderr is closed (`lierl run … 2>&1 | head`): the sweep's
/// messages are dropped, its workers keep running and its results are written as ever.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($arg)*);
    }};
}

pub mod backend;
mod choices;
pub mod contract;
pub mod estimate;
pub mod exit;
pub mod grid;
pub mod job;
pub mod report;
pub mod schema;
pub mod status;
pub mod store;
pub mod text;
