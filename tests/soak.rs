//! The soak test: a fake sweep run again and again while workers and lierl itself are killed at
//! random moments (SIGKILL of a worker, SIGKILL or SIGTERM of lierl, a terminal's SIGINT to its
//! process group), with retries and a timeout on. Whatever was finished stays finished, byte for
//! byte, and the same command completes the sweep at the end. Seeded (`LIERL_SOAK_SEED`) and bounded
//! (`LIERL_SOAK_SECONDS`, default 25 s) so that it runs in `make test`.

mod common;

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

/// A small seeded generator (xorshift64*): the faults of a failing run can be replayed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// Every file of every finished job (its result: metrics, DONE, job file, provenance), by path.
fn finished_files(results: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    for dir in lierl::store::finished_job_dirs(results).unwrap_or_default() {
        for name in ["eval.csv", "summary.csv", "result.json", "DONE", "job.json", "provenance.json"] {
            if let Ok(bytes) = std::fs::read(dir.join(name)) {
                files.insert(dir.join(name), bytes);
            }
        }
    }
    files
}

fn running_workers(results: &Path) -> Vec<u32> {
    lierl::status::job_dirs(results).unwrap_or_default().iter().filter_map(|d| lierl::store::read_running(d)).map(|r| r.pid).collect()
}

fn start(grid: &Path) -> std::process::Child {
    Command::new(assert_cmd::cargo::cargo_bin("lierl"))
        .current_dir(repo())
        .arg("run")
        .arg(grid)
        .args(["--workers", "2", "--retries", "2", "--timeout", "20"])
        .env("FAKE_WORKER_SLEEP", "0.4")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap()
}

#[test]
fn finished_results_survive_random_kills_byte_for_byte() {
    let seed: u64 = std::env::var("LIERL_SOAK_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0x5eed);
    let seconds: u64 = std::env::var("LIERL_SOAK_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(25);
    let mut rng = Rng(seed | 1);
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "soak", &TWO_BY_TWO.replace("seeds = 1", "seeds = 3"));
    let results = dir.path().join("results");
    let mut kept: BTreeMap<PathBuf, Vec<u8>> = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let mut rounds = Vec::new();
    while Instant::now() < deadline {
        let mut run = start(&grid);
        std::thread::sleep(Duration::from_millis(100 + rng.below(900)));
        let fault = rng.below(5);
        match fault {
            0 => {
                if let Some(&pid) = running_workers(&results).first() {
                    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                }
            }
            1 => unsafe {
                libc::kill(run.id() as i32, libc::SIGKILL);
            },
            2 => unsafe {
                libc::kill(run.id() as i32, libc::SIGTERM);
            },
            3 => unsafe {
                libc::kill(-(run.id() as i32), libc::SIGINT); // a terminal's Ctrl-C
            },
            _ => {} // no fault: it may finish
        }
        let status = loop {
            if let Some(status) = run.try_wait().unwrap() {
                break status;
            }
            if Instant::now() > deadline + Duration::from_secs(120) {
                let _ = run.kill();
                panic!("lierl did not end after fault {fault} (seed {seed}, rounds {rounds:?})");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        rounds.push((fault, status.code()));
        // Nothing finished before this round changed or went missing.
        let now = finished_files(&results);
        for (path, bytes) in &kept {
            assert_eq!(now.get(path), Some(bytes), "{} changed after fault {fault} (seed {seed}, rounds {rounds:?})", path.display());
        }
        kept = now;
    }
    // The same command completes the sweep.
    let out = lierl().arg("run").arg(&grid).args(["--workers", "2"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let done = finished_files(&results);
    for (path, bytes) in &kept {
        assert_eq!(done.get(path), Some(bytes), "{} changed by the last run (seed {seed})", path.display());
    }
    assert_eq!(lierl::store::finished_job_dirs(&results).unwrap().len(), 12, "rounds {rounds:?}");
    assert!(rounds.len() >= 5, "only {} rounds in {seconds} s", rounds.len());
}
