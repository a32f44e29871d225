//! Helpers shared by the integration tests: temporary sweeps and the real `lierl` binary.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use assert_cmd::Command;

/// The fake worker's usual small grid: 2 states × 2 actions × 1 seed of task A, two evaluations.
pub const TWO_BY_TWO: &str = r#"
state_reprs = ["tangent", "quat"]
action_reprs = ["tangent", "rm"]
seeds = 1
[eval]
every = 64
episodes = 8
[[tasks]]
name = "direct"
total_steps = 128
"#;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn lierl() -> Command {
    let mut cmd = Command::cargo_bin("lierl").expect("the lierl binary is built");
    cmd.current_dir(repo());
    cmd
}

/// A grid file in `dir` that runs the fake worker (stdlib Python) instead of the real one.
pub fn fake_grid(dir: &Path, name: &str, body: &str) -> PathBuf {
    let worker = repo().join("tests/fake_worker.py");
    let text = format!(
        "name = \"{name}\"\nresults = \"{}\"\n{body}\n[worker]\ncommand = [\"python3\", \"{}\"]\n",
        dir.join("results").display(),
        worker.display()
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// A fake-worker grid in `dir` whose results go to `dir/results/<name>`: one of several sweeps
/// side by side (the prior reads the sweeps beside a sweep's results).
pub fn fake_grid_beside(dir: &Path, name: &str, body: &str) -> PathBuf {
    let grid = fake_grid(dir, name, body);
    let text = std::fs::read_to_string(&grid).unwrap().replace("results\"", &format!("results/{name}\""));
    std::fs::write(&grid, text).unwrap();
    grid
}

pub fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Job directories under a results dir that hold a DONE marker.
pub fn done_dirs(results: &Path) -> Vec<PathBuf> {
    lierl::store::finished_job_dirs(results).unwrap_or_default()
}
