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

pub fn start_run(grid: &std::path::Path, mode: &str) -> std::process::Child {
    let once = grid.with_extension("once");
    std::process::Command::new(assert_cmd::cargo::cargo_bin("lierl"))
        .current_dir(repo())
        .env("FAKE_WORKER_ONCE_FILE", once)
        .arg("run")
        .arg(grid)
        .args(["--workers", "1"])
        .env("FAKE_WORKER_MODE", mode)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until some job of `results` has a running worker; return its pid.
pub fn running_worker(results: &std::path::Path) -> u32 {
    for _ in 0..200 {
        for dir in lierl::status::job_dirs(results).unwrap_or_default() {
            if let Some(r) = lierl::store::read_running(&dir) {
                return r.pid;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    panic!("no worker started under {}", results.display());
}

pub fn alive(pid: u32) -> bool {
    // A zombie still answers kill(0): read its state instead.
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "))
}

pub fn wait_gone(pid: u32) -> bool {
    (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        !alive(pid)
    })
}

/// Two fake grids with their own results directories: (tempdir, grid paths, results paths).
pub fn two_grids() -> (tempfile::TempDir, [std::path::PathBuf; 2], [std::path::PathBuf; 2]) {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let grids = [fake_grid(&a, "first", TWO_BY_TWO), fake_grid(&b, "second", TWO_BY_TWO)];
    (dir, grids, [a.join("results"), b.join("results")])
}

/// Job directories (finished or not) under a results directory.
pub fn job_dirs(results: &std::path::Path) -> usize {
    walk(results).into_iter().filter(|d| d.file_name().is_some_and(|n| n.to_string_lossy().starts_with("seed-"))).count()
}

pub fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if entry.path().is_dir() {
            out.push(entry.path());
            out.extend(walk(&entry.path()));
        }
    }
    out
}

/// When each finished job of `results` started and ended (the fake worker's `fake_span`).
pub fn spans(results: &std::path::Path) -> Vec<(f64, f64)> {
    done_dirs(results)
        .iter()
        .map(|d| {
            let text = std::fs::read_to_string(d.join("fake_span")).unwrap();
            let v: Vec<f64> = text.split_whitespace().map(|x| x.parse().unwrap()).collect();
            (v[0], v[1])
        })
        .collect()
}
