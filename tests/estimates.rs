//! `lierl plan`'s and `lierl run`'s estimates against a fake worker — measured rates (this machine's
//! since its boot, else this CPU's), the prior from other sweeps, `--calibrate`, partial jobs, shared
//! cores — and `--time-budget`: what it starts, how it packs a queue, how it stops and continues.

mod common;

use std::time::Duration;

use common::*;

#[test]
fn plan_counts_jobs_and_estimates_from_measured_rates() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "plan", TWO_BY_TWO);
    let out = lierl().arg("plan").arg(&grid).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("4 jobs, 0 done, 0 partial, 4 new"), "{text}");
    // No rate of its own yet (at most the prior from the committed sweeps, as `lierl run` would).
    assert!(text.contains("direct: 4 job(s) left") && !text.contains("median measured rate"), "{text}");

    // Finish two jobs (the fake worker records 2 s for 128 steps), then plan the rest.
    let two = fake_grid(dir.path(), "plan_two", &TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]"));
    assert!(lierl().arg("run").arg(&two).output().unwrap().status.success());
    let out = lierl().arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("4 jobs, 2 done, 0 partial, 2 new"), "{text}");
    assert!(text.contains("direct: 2 job(s) left, 4 s of worker time"), "{text}");
}

/// Before a sweep has finished a job, `plan` scales the finished jobs of other sweeps beside it to
/// the new settings (a prior estimate), and compares the two once the sweep's own jobs finish.
#[test]
fn plan_estimates_a_new_sweep_from_other_sweeps_before_its_first_job() {
    let dir = tempfile::tempdir().unwrap();
    // Settings under which the jobs train (train_freq ≤ total_steps, one-env-step episodes done by then).
    let trained = TWO_BY_TWO.replace("[eval]", "[algorithm]\ntrain_freq = 64\n[env]\nepisode_steps = 2\n[eval]");
    // The fake worker's jobs: 2 s of wall time, 1 s of it in updates, per job.
    let first = fake_grid_beside(dir.path(), "first", &trained);
    assert!(lierl().arg("run").arg(&first).output().unwrap().status.success());
    // Finished job folders beside the sweeps that belong to no sweep (a copy among other data) are
    // not walked into: the references are the sweeps' own jobs.
    std::fs::create_dir_all(dir.path().join("results/stray/deep")).unwrap();
    let copied = std::process::Command::new("cp").arg("-r").arg(dir.path().join("results/first/direct")).arg(dir.path().join("results/stray/deep/")).status().unwrap();
    assert!(copied.success() && !done_dirs(&dir.path().join("results/stray")).is_empty());
    let second = fake_grid_beside(dir.path(), "second", &trained.replace("seeds = 1", "seeds = 2"));
    let plan = lierl().arg("plan").arg(&second).output().unwrap();
    let text = String::from_utf8_lossy(&plan.stdout).into_owned();
    // 8 jobs of the same settings: 8 × 2 s, from the 4 jobs of sweep "first" — the estimate `lierl
    // run` starts them by, and the prior's own line with where it comes from.
    assert!(text.contains("direct: 8 job(s) left, 16 s of worker time at the prior from other sweeps' finished jobs (below)"), "{text}");
    assert!(text.contains("prior estimate: 16 s of worker time") && text.contains("from 4 finished job(s) of other sweeps"), "{text}");
    // Double the batch: the update work doubles, the rest does not (8 × (2 × 1 + 1) s).
    let bigger = fake_grid_beside(dir.path(), "bigger", &trained.replace("seeds = 1", "seeds = 2").replace("train_freq = 64", "train_freq = 64\nbatch_size = 8192"));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&bigger).output().unwrap().stdout).into_owned();
    assert!(text.contains("prior estimate: 24 s of worker time"), "{text}");
    // A precision no reference ran with: said, since bfloat16 runs ~3× faster than float32.
    let bf16 = fake_grid_beside(dir.path(), "bf16", &trained.replace("train_freq = 64", "train_freq = 64\nupdate_precision = \"bfloat16\""));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&bf16).output().unwrap().stdout).into_owned();
    assert!(text.contains("(no reference job ran with bfloat16 updates"), "{text}");
    // Another task than any reference job's: no estimate, said so (not "0 s of worker time").
    let arm = fake_grid_beside(dir.path(), "arm", &trained.replace("name = \"direct\"", "name = \"arm\""));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&arm).output().unwrap().stdout).into_owned();
    assert!(text.contains("prior estimate: none — the 4 finished job(s) of other sweeps") && text.contains("other tasks than this grid's arm"), "{text}");
    assert!(!text.contains("0 s of worker time"), "{text}");
    // Once the sweep's jobs finish, plan checks the prior against what they took (the fake's 2 s each).
    assert!(lierl().arg("run").arg(&second).output().unwrap().status.success());
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&second).output().unwrap().stdout).into_owned();
    assert!(
        text.contains("prior check: for the 8 finished job(s) (on this machine since it booted, as the prior's) the prior estimate (from other sweeps) said 16 s, they took 16 s (1.00×"),
        "{text}"
    );
}

/// A task that only another CPU model ran (tasks B and C of the reduced reproduction, run on the
/// Xeon, planned on the EPYC): `plan`'s prior takes its time outside the updates from that CPU's
/// jobs, scaled by this CPU's time over theirs on a task both ran, and says so.
#[test]
fn plan_scales_a_task_only_another_cpu_ran_through_a_task_both_ran() {
    let dir = tempfile::tempdir().unwrap();
    let trained = TWO_BY_TWO.replace("[eval]", "[algorithm]\ntrain_freq = 64\n[env]\nepisode_steps = 2\n[eval]");
    let sweep = |name: &str, body: &str| fake_grid_beside(dir.path(), name, body);
    let arm = trained.replace("name = \"direct\"", "name = \"arm\"");
    // The fake's jobs spend 1 s in updates. On the other CPU a task-A job takes 2 s and a task-B job
    // 5 s; here a task-A job takes 3 s: twice the other CPU's 1 s outside the updates.
    for (name, body, cpu, wall) in [("there_a", &trained, "Other CPU 9000", "2.0"), ("there_b", &arm, "Other CPU 9000", "5.0"), ("here_a", &trained, "", "3.0")] {
        let mut run = lierl();
        run.arg("run").arg(sweep(name, body)).env("FAKE_WORKER_WALL", wall);
        if !cpu.is_empty() {
            run.env("FAKE_WORKER_CPU_MODEL", cpu);
        }
        let out = run.output().unwrap();
        assert!(out.status.success(), "{name}: {}", stderr(&out));
    }
    let new_b = sweep("new_b", &arm.replace("seeds = 1", "seeds = 2"));
    let out = lierl().arg("plan").arg(&new_b).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{}", stderr(&out));
    // 8 jobs × (1 s of updates at this CPU's rate + 4 s outside them on the other CPU × 2).
    assert!(text.contains("prior estimate: 72 s of worker time"), "{text}");
    assert!(
        text.contains("(arm: no reference job of this CPU ran it; its time outside the updates is from 4 job(s) on Other CPU 9000, scaled by 2.00×"),
        "{text}"
    );
    // Task A, which this CPU ran, is this CPU's own (8 × 3 s), and says nothing of another CPU.
    let new_a = sweep("new_a", &trained.replace("seeds = 1", "seeds = 2"));
    let text = String::from_utf8_lossy(&lierl().arg("plan").arg(&new_a).output().unwrap().stdout).into_owned();
    assert!(text.contains("prior estimate: 24 s of worker time") && !text.contains("Other CPU"), "{text}");
}

/// `plan --calibrate` runs one short job per kind (task, action, algorithm, precision, batch) with the
/// worker, scales its measured rates to the jobs left, and writes nothing into the sweep's results.
#[test]
fn plan_calibrate_measures_each_kind_of_job_and_leaves_the_results_alone() {
    let dir = tempfile::tempdir().unwrap();
    let body = TWO_BY_TWO
        .replace("every = 64", "every = 640")
        .replace("total_steps = 128", "total_steps = 6400")
        .replace("[eval]", "[algorithm]\ntrain_freq = 64\n[eval]");
    let grid = fake_grid(dir.path(), "calib", &body);
    let out = lierl().args(["plan", "--calibrate", "--cores-per-worker", "1", "--workers", "2"]).arg(&grid).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    // The fake worker: 1 s of updates, 0.5 s of rollout, 0.1 s per evaluation, whatever the length.
    // learning_starts is 1,536 here (the first call after every env's first episode). Calibration
    // runs: 1,536 + 3 · 64 = 1,728 steps, 120 updates; a real job: (6,400 − 1,536)/64 · 40 = 3,040
    // updates, 6,400 steps, 11 evaluations: 3040/120 · 1 + 6400/1728 · 0.5 + 11 · 0.1 = 28.3 s; 4 jobs 113 s.
    assert!(
        text.contains("calibrated estimate: 113 s of worker time, 57 s on 2 worker(s) of 1 core(s) — from 2 short run(s)"),
        "{text}\n{}",
        stderr(&out)
    );
    assert!(!dir.path().join("results").exists(), "plan --calibrate wrote into the sweep's results");
}

/// `--time-budget`: at its end the running workers are stopped like on Ctrl-C (checkpoints kept,
/// nothing recorded as failed, nothing started after), lierl exits 3, and the same command
/// continues; bad durations and other backends are refused before anything runs.
#[test]
fn a_time_budget_stops_the_workers_at_its_end_and_the_same_command_continues() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "budget", TWO_BY_TWO);
    let results = dir.path().join("results");
    let start = std::time::Instant::now();
    // Run where no other sweep's finished jobs lie (the prior looks in ./experiments/results too, and
    // its start-up of a few seconds a job would not fit 3 s): no estimate, so the first job starts.
    let out = lierl()
        .arg("run")
        .arg(&grid)
        .args(["--workers", "1", "--time-budget", "3s"])
        .current_dir(dir.path())
        .env("FAKE_WORKER_MODE", "sleep")
        .env("FAKE_WORKER_ONCE_FILE", dir.path().join("once"))
        .output()
        .unwrap();
    let took = start.elapsed();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("time budget used up: the running workers were stopped"), "{err}");
    assert!(err.contains("run the same command again to continue"), "{err}");
    assert!(took >= Duration::from_secs(3) && took < Duration::from_secs(12), "the budget was 3 s, the run took {took:?}");
    let started: Vec<_> = lierl::status::job_dirs(&results).unwrap().into_iter().filter(|d| d.join("fake_attempts").exists()).collect();
    assert_eq!(started.len(), 1, "the sleeping job only, nothing after the deadline: {started:?}");
    assert!(!started[0].join("FAILED.json").exists(), "stopped by the budget, not failed");
    let status = lierl().arg("status").arg(&results).output().unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("1 interrupted"), "{}", String::from_utf8_lossy(&status.stdout));

    let again = lierl().arg("run").arg(&grid).args(["--time-budget", "10m"]).output().unwrap();
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(done_dirs(&results).len(), 4);

    for (budget, says) in [("0", "shorter than a second"), ("2x", "unknown unit \"x\""), ("h", "not a duration"), ("", "empty"), ("1h30", "30 has no unit")] {
        let out = lierl().arg("run").arg(&grid).args(["--time-budget", budget]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{budget:?}");
        assert!(stderr(&out).contains(says), "{budget:?}: {}", stderr(&out));
    }
    let slurm = lierl().arg("run").arg(&grid).args(["--backend", "slurm", "--time-budget", "1h"]).output().unwrap();
    assert_eq!(slurm.status.code(), Some(2));
    assert!(stderr(&slurm).contains("--time-budget is for the local backend"), "{}", stderr(&slurm));
}

/// Under a time budget a job starts only if its estimate (the rate its task's finished jobs measured
/// on this CPU) fits what is left: jobs that cannot finish are left for later instead of being cut at
/// the end, and lierl says so and exits 3 at once, not after waiting out the budget.
#[test]
fn a_time_budget_starts_only_the_jobs_whose_estimate_fits() {
    let dir = tempfile::tempdir().unwrap();
    let body = TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]").replace("seeds = 1", "seeds = 2");
    let grid = fake_grid(dir.path(), "fits", &body);
    let results = dir.path().join("results");
    // Seed 0's two jobs record 100 s each for their 128 steps (on this CPU, as the fake reads it).
    // (Run where no other sweep's finished jobs lie: the prior looks in ./experiments/results too.)
    let first = lierl().arg("run").arg(&grid).args(["--seeds", "0", "--time-budget", "1h"]).current_dir(dir.path()).env("FAKE_WORKER_WALL", "100").output().unwrap();
    assert!(first.status.success(), "{}", stderr(&first));
    // Nothing finished anywhere yet: no estimate, said so (not "-0 s of worker time"), and the jobs start.
    assert!(
        stderr(&first).contains("no estimate yet for the 2 job(s) left: no finished job of their kind to measure a rate from; under the time budget they start"),
        "{}",
        stderr(&first)
    );

    let start = std::time::Instant::now();
    let out = lierl().arg("run").arg(&grid).args(["--time-budget", "60s", "--workers", "2"]).output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(start.elapsed() < Duration::from_secs(30), "nothing fitted, so nothing was waited for: {err}");
    assert!(err.contains("estimate for the 2 job(s) left: 3.3 min of worker time, 100 s on 2 worker(s) (2 from this sweep's measured rates)") && err.contains("0 of them fit"), "{err}");
    assert!(err.contains("sweep fits: none of its 2 job(s) left is started (their estimates exceed what is left of the time budget)"), "{err}");
    assert!(!err.contains("running 2 job(s)"), "nothing is said to run: {err}");
    assert_eq!(done_dirs(&results).len(), 2, "no job started");
    assert!(!lierl::status::job_dirs(&results).unwrap().iter().any(|d| d.to_string_lossy().contains("seed-1") && d.join("fake_attempts").exists()));

    let out = lierl().arg("run").arg(&grid).args(["--time-budget", "1h"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("2 of them fit"), "{}", stderr(&out));
    assert_eq!(done_dirs(&results).len(), 4);
}

/// A queue's budget line for a later grid counts its jobs after the earlier grids' (they hold the
/// workers first), and a later grid's jobs that fit run where an earlier grid's do not.
#[test]
fn a_queue_under_a_time_budget_is_packed_in_its_order() {
    let dir = tempfile::tempdir().unwrap();
    let one = TWO_BY_TWO.replace(r#"state_reprs = ["tangent", "quat"]"#, r#"state_reprs = ["tangent"]"#).replace(r#"action_reprs = ["tangent", "rm"]"#, r#"action_reprs = ["tangent"]"#).replace("seeds = 1", "seeds = 3");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let (first, second) = (fake_grid(&a, "first", &one), fake_grid(&b, "second", &one));
    // Seed 0 of each records its rate: the first grid's jobs take 40 s, the second's 1,000 s.
    for (grid, wall) in [(&first, "40"), (&second, "1000")] {
        let out = lierl().arg("run").arg(grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", wall).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    // 100 s on one worker: the first grid's two jobs fit (40 + 40 s), then nothing of the second.
    let out = lierl().arg("run").arg(&second).arg(&first).args(["--workers", "1", "--time-budget", "100s"]).env("FAKE_WORKER_WALL", "40").output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("sweep second: none of its 2 job(s) left is started"), "{err}");
    assert!(err.contains("2 of them fit the"), "{err}");
    assert!(err.contains("sweep first: 2 finished, 0 failed"), "{err}");
    assert_eq!((done_dirs(&a.join("results")).len(), done_dirs(&b.join("results")).len()), (3, 1));

    // Both grids 40 s a job, 100 s on one worker: the first grid's two fit, the second's none after them.
    let (c, d) = (dir.path().join("c"), dir.path().join("d"));
    std::fs::create_dir_all(&c).unwrap();
    std::fs::create_dir_all(&d).unwrap();
    let (third, fourth) = (fake_grid(&c, "third", &one), fake_grid(&d, "fourth", &one));
    for grid in [&third, &fourth] {
        let out = lierl().arg("run").arg(grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "40").output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let out = lierl().arg("run").arg(&third).arg(&fourth).args(["--workers", "1", "--time-budget", "100s"]).env("FAKE_WORKER_WALL", "40").output().unwrap();
    let err = stderr(&out);
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("of them fit the")).collect();
    assert_eq!(lines.len(), 2, "{err}");
    assert!(lines[0].contains("; 2 of them fit") && lines[1].contains("; 0 of them fit"), "{err}");
}

/// A rate measured on another CPU model does not stand for this machine's once a job has run here:
/// `plan` estimates from this CPU's finished jobs, and says so where it has only other CPUs' rates.
#[test]
fn plan_prefers_the_rates_measured_on_this_cpu() {
    let Some(here) = lierl::backend::local::cpu_model() else {
        eprintln!("skipped: this machine's /proc/cpuinfo has no model name, so no job can be matched to it");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let body = TWO_BY_TWO.replace("seeds = 1", "seeds = 3");
    let grid = fake_grid(dir.path(), "cpus", &body);
    let run = |seeds: &str, wall: &str, cpu: &str| {
        let out = lierl().arg("run").arg(&grid).args(["--seeds", seeds]).env("FAKE_WORKER_WALL", wall).env("FAKE_WORKER_CPU_MODEL", cpu).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    };
    // Run from the temporary folder: no committed sweep (experiments/results) makes a prior that
    // would take the place of another CPU's rate.
    let plan = || String::from_utf8_lossy(&lierl().current_dir(dir.path()).arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap().stdout).into_owned();
    run("0", "1280", "Another CPU Model @ 1.0GHz"); // 10 s per env step there
    let text = plan();
    assert!(text.contains("direct: 8 job(s) left, 2.8 h of worker time at the median measured rate of 4 finished job(s)"), "{text}");
    assert!(text.contains(&format!("measured on Another CPU Model @ 1.0GHz, not on this machine's {here}")), "{text}");
    run("1", "128", &here); // 1 s per env step here
    let text = plan();
    assert!(text.contains("direct: 4 job(s) left, 8.5 min of worker time at the median measured rate of 4 finished job(s); each job at its own kind's rate"), "{text}");
    assert!(!text.contains("measured on Another CPU"), "{text}");
}

/// Machines of one CPU model differ in speed (two AMD EPYC VMs of this project's: ~1.7×): a sweep's
/// rates measured before this machine booted give way, in `run --time-budget`, to a prior from other
/// sweeps' jobs that ran here since the boot, and once jobs finish here their rate alone counts.
#[test]
fn estimates_prefer_the_jobs_that_ran_on_this_machine_since_it_booted() {
    let dir = tempfile::tempdir().unwrap();
    let trained = TWO_BY_TWO.replace("[eval]", "[algorithm]\ntrain_freq = 64\n[env]\nepisode_steps = 2\n[eval]");
    let beside = |name: &str, body: &str| fake_grid_beside(dir.path(), name, body);
    let boot = "2020-01-01T00:00:00Z"; // this machine booted then (LIERL_BOOT_TIME), long before the runs
    let other = beside("other", &trained); // the fake's 2 s a job, run here: the prior
    assert!(lierl().arg("run").arg(&other).env("LIERL_BOOT_TIME", boot).output().unwrap().status.success());
    let mine = beside("mine", &trained.replace("seeds = 1", "seeds = 2"));
    let out = lierl().arg("run").arg(&mine).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "1280").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    // Seed 0's jobs ran before the boot (on another machine of this CPU model, say): 10 s per env step.
    for job in done_dirs(&dir.path().join("results/mine")) {
        let path = job.join("provenance.json");
        let mut record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        record["started"] = "2001-01-01T00:00:00Z".into();
        std::fs::write(&path, record.to_string()).unwrap();
    }
    let plan = |grid: &std::path::Path| {
        let out = lierl().arg("plan").arg(grid).args(["--workers", "1"]).env("LIERL_BOOT_TIME", boot).output().unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let text = plan(&mine);
    // The plan says what `lierl run` will start the jobs by: the prior, over the rate it replaces.
    assert!(
        text.contains(
            "direct: 4 job(s) left, 8 s of worker time at the prior from other sweeps' jobs that ran on this machine since it booted (below), \
             in place of this sweep's median rate of 4 finished job(s), measured before this machine booted (on another machine of its CPU \
             model, perhaps): 85.3 min at that rate"
        ),
        "{text}"
    );
    assert!(text.contains("prior estimate: 8 s of worker time") && text.contains("(the reference jobs are those that ran on this machine since it booted)"), "{text}");
    // The prior (this machine's) is not checked against another machine's seconds.
    assert!(text.contains("prior check: none — the prior is from jobs that ran on this machine since it booted, and none of this sweep's 4 finished job(s) did"), "{text}");
    // Held to those rates, no job of seed 1 would fit 10 minutes; at the prior's, all four do.
    let out = lierl().arg("run").arg(&mine).args(["--time-budget", "10m"]).env("LIERL_BOOT_TIME", boot).env("FAKE_WORKER_WALL", "128").output().unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("4 from other sweeps' (the prior); 4 of them over this sweep's own rates, measured before this machine booted"), "{err}");
    assert!(err.contains("; 4 of them fit the"), "{err}");
    assert_eq!(done_dirs(&dir.path().join("results/mine")).len(), 8);
    // Seed 1 ran here (1 s per env step): a third seed is held to its rate alone, not to all 8 jobs'.
    let mine = beside("mine", &trained.replace("seeds = 1", "seeds = 3"));
    let text = plan(&mine);
    assert!(text.contains("direct: 4 job(s) left, 8.5 min of worker time at the median measured rate of 4 finished job(s); each job at its own kind's rate"), "{text}");
    assert!(text.contains("prior check: for the 4 finished job(s) that ran on this machine since it booted, as the prior's (not the 4 that ran before)"), "{text}");
    // Without a boot time to go by (or on a machine booted after every run) all of this CPU's count.
    let out = lierl().arg("plan").arg(&mine).args(["--workers", "1"]).env("LIERL_BOOT_TIME", "2999-01-01T00:00:00Z").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("direct: 4 job(s) left, 85.3 min of worker time at the median measured rate of 8 finished job(s) (measured before this machine booted"), "{text}");
}

/// `lierl plan` estimates the jobs left as `lierl run` starts them: a partial job at the env steps
/// it has left (its eval.csv's last evaluation; it resumes from a checkpoint at or near it), and
/// the same worker time in both.
#[test]
fn plan_and_run_estimate_a_partial_job_at_the_steps_it_has_left() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "partial", &TWO_BY_TWO.replace("seeds = 1", "seeds = 2"));
    let lierl_here = || {
        let mut cmd = lierl();
        cmd.current_dir(dir.path()); // no committed sweep's prior
        cmd
    };
    let out = lierl_here().arg("run").arg(&grid).args(["--seeds", "0"]).env("FAKE_WORKER_WALL", "128").output().unwrap(); // 1 s per env step
    assert!(out.status.success(), "{}", stderr(&out));
    // One job of seed 1 stopped after 96 of its 128 env steps.
    let plan = lierl_here().arg("plan").arg(&grid).arg("--json").output().unwrap();
    let value: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    let new = value["jobs"].as_array().unwrap().iter().find(|j| j["state"] == "new").expect("a new job");
    let job_dir = std::path::PathBuf::from(new["dir"].as_str().unwrap());
    std::fs::create_dir_all(&job_dir).unwrap();
    std::fs::write(job_dir.join("job.json"), new["job"].to_string()).unwrap();
    std::fs::write(job_dir.join("eval.csv"), "env_steps,success_rate\n0,0.0\n96,0.5\n").unwrap();
    let text = String::from_utf8_lossy(&lierl_here().arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap().stdout).into_owned();
    assert!(text.contains("4 jobs, 4 done, 1 partial, 3 new") || text.contains("8 jobs, 4 done, 1 partial, 3 new"), "{text}");
    // 3 × 128 s + 32 s = 416 s, where the whole job would be 512 s.
    assert!(text.contains("direct: 4 job(s) left, 6.9 min of worker time at the median measured rate of 4 finished job(s)") && text.contains("(1 partly run)"), "{text}");
    let out = lierl_here().arg("run").arg(&grid).args(["--workers", "1", "--time-budget", "1h"]).env("FAKE_WORKER_WALL", "128").output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("estimate for the 4 job(s) left: 6.9 min of worker time"), "{}", stderr(&out));
}

/// A one-thread run that other work shared its core with took longer than the job costs: the
/// estimates count it at its CPU seconds, and say so; a run that had its core counts at its wall
/// seconds. The seeds `--seeds` leaves out measure rates too.
#[test]
fn plan_counts_a_run_that_shared_its_core_at_its_cpu_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "shared", &TWO_BY_TWO.replace("seeds = 1", "seeds = 3"));
    let run = |seeds: &str, wall: &str, cpu: &str| {
        let out = lierl().arg("run").arg(&grid).args(["--seeds", seeds]).env("FAKE_WORKER_WALL", wall).env("FAKE_WORKER_CPU_SECONDS", cpu).output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    };
    let plan = || String::from_utf8_lossy(&lierl().arg("plan").arg(&grid).args(["--workers", "1"]).output().unwrap().stdout).into_owned();
    run("0", "256", "128"); // half of its core: 1 s per env step alone, not 2
    let text = plan();
    assert!(
        text.contains("direct: 8 job(s) left, 17.1 min of worker time at the median measured rate of 4 finished job(s) (4 of them at their CPU seconds: other work shared their core)"),
        "{text}"
    );
    run("1", "1280", "1200"); // 94 % of its core: its wall seconds, 10 s per env step
    let text = plan();
    assert!(text.contains("direct: 4 job(s) left, 85.3 min of worker time at the median measured rate of 8 finished job(s) (4 of them at their CPU seconds"), "{text}");
    // `--seeds 2` runs seed 2 only, held to the rates its sweep's seeds 0 and 1 measured.
    let out = lierl().arg("plan").arg(&grid).args(["--seeds", "2", "--workers", "1"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("direct: 4 job(s) left, 85.3 min of worker time at the median measured rate of 8 finished job(s)"), "{}", String::from_utf8_lossy(&out.stdout));
    let out = lierl().arg("run").arg(&grid).args(["--seeds", "2", "--time-budget", "1h"]).env("FAKE_WORKER_WALL", "2").output().unwrap();
    assert!(stderr(&out).contains("from this sweep's measured rates, 4 of whose finished runs count at their CPU seconds: other work shared their core"), "{}", stderr(&out));
}

/// The estimates are asked again as each job is about to start: on a new machine (or a new sweep)
/// the first job to finish sets the rate the rest are held to.
#[test]
fn a_time_budget_learns_the_rate_from_the_jobs_that_finish_meanwhile() {
    let dir = tempfile::tempdir().unwrap();
    let grid = fake_grid(dir.path(), "learns", TWO_BY_TWO);
    let results = dir.path().join("results");
    // Each job records 1,000 s: once the first has finished, no other fits the 60 s budget.
    let out = lierl().arg("run").arg(&grid).args(["--workers", "1", "--time-budget", "60s"]).env("FAKE_WORKER_WALL", "1000").output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("4 of them fit"), "before any job of the sweep finished, all fitted: {err}");
    assert!(err.contains("1 finished, 0 failed, 3 not started (their estimates exceed what is left of the time budget)"), "{err}");
    assert_eq!(done_dirs(&results).len(), 1);
}

/// A job is held to the rate of the finished jobs of its own kind (its action representation, …)
/// where there are some: cheap kinds still start when a costly kind no longer fits.
#[test]
fn a_time_budget_holds_each_job_to_its_own_kinds_rate() {
    let dir = tempfile::tempdir().unwrap();
    let tangent_only = TWO_BY_TWO.replace("action_reprs = [\"tangent\", \"rm\"]", "action_reprs = [\"tangent\"]").replace("seeds = 1", "seeds = 2");
    let grid = fake_grid(dir.path(), "kinds", &tangent_only);
    let run = |extra: &[&str], wall: &str| lierl().arg("run").arg(&grid).args(extra).env("FAKE_WORKER_WALL", wall).output().unwrap();
    assert!(run(&["--seeds", "0"], "10").status.success()); // tangent actions: 10 s a job
    fake_grid(dir.path(), "kinds", &TWO_BY_TWO.replace("seeds = 1", "seeds = 2")); // the same file, now with rm too
    assert!(run(&["--seeds", "0"], "1000").status.success()); // rm actions: 1,000 s a job
    let out = run(&["--time-budget", "5m"], "10");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("2 of them fit"), "{err}");
    assert!(err.contains("2 finished, 0 failed, 2 not started"), "{err}");
    let results = dir.path().join("results");
    let done: Vec<String> = done_dirs(&results).iter().map(|d| d.strip_prefix(&results).unwrap().display().to_string()).collect();
    assert_eq!(done.iter().filter(|d| d.contains("/rm/")).count(), 2, "only seed 0 of rm: {done:?}");
    assert_eq!(done.len(), 6, "{done:?}");
}
