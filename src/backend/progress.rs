//! What `lierl run` shows while a sweep runs, on every backend: an overall bar (done, running, failed, ETA) and one
//! line per running worker (its job, env step, latest success rate) on a terminal; plain log lines
//! otherwise. Worker progress comes from the worker's JSON line protocol (docs/protocol.md).

use std::io::IsTerminal;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::job::Job;
use super::Outcome;
use crate::store::Failure;

/// One parsed progress line of the worker protocol.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkerEvent {
    Start { total_steps: u64 },
    Progress { env_steps: u64, total_steps: u64 },
    Eval { env_steps: u64, success_rate: f64 },
    /// Something the user should see that does not stop the run (a resume on another kind of CPU).
    Warning { message: String },
    Done,
}

impl WorkerEvent {
    /// Parse one stdout line; lines that are not protocol lines for this job are ignored.
    pub fn parse(line: &str, job_id: &str) -> Option<WorkerEvent> {
        let value: serde_json::Value = serde_json::from_str(line.trim()).ok()?;
        if value.get("job_id")?.as_str()? != job_id {
            return None;
        }
        let u = |k: &str| value.get(k).and_then(|v| v.as_u64());
        match value.get("event")?.as_str()? {
            "start" => Some(WorkerEvent::Start { total_steps: u("total_steps")? }),
            "progress" => Some(WorkerEvent::Progress { env_steps: u("env_steps")?, total_steps: u("total_steps")? }),
            "eval" => Some(WorkerEvent::Eval {
                env_steps: u("env_steps")?,
                success_rate: value.get("success_rate")?.as_f64()?,
            }),
            "done" => Some(WorkerEvent::Done),
            "warning" => Some(WorkerEvent::Warning { message: value.get("message")?.as_str()?.to_string() }),
            _ => None,
        }
    }
}

#[derive(Default)]
struct SlotState {
    label: String,
    env_steps: u64,
    total_steps: u64,
    success_rate: Option<f64>,
    /// The env step its job's steps have been counted to in `Inner::advanced` (None before its first
    /// report: a resumed job reports from its checkpoint's step, which this run did not do).
    counted: Option<u64>,
}

struct Inner {
    bars: Option<(MultiProgress, ProgressBar, Vec<ProgressBar>)>,
    slots: Vec<SlotState>,
    total: u64,
    done: u64,
    failed: u64,
    running: u64,
    /// The env steps the run's jobs have left at its start (a resumed job's from its checkpoint),
    /// and those its workers have done since: the ETA is the rest at the pace so far.
    steps_left: u64,
    advanced: u64,
    started: std::time::Instant,
}

/// Seconds until `left` more env steps are done at the pace of `advanced` in `elapsed` seconds; None
/// before there is a pace to go by (the first seconds, or nothing advanced yet).
pub fn eta_seconds(left: u64, advanced: u64, elapsed: f64) -> Option<f64> {
    (advanced > 0 && elapsed >= 1.0).then(|| left.saturating_sub(advanced) as f64 * elapsed / advanced as f64)
}

#[derive(Clone)]
pub struct Progress(Arc<Mutex<Inner>>);

impl Progress {
    /// `total` jobs to run on `slots` workers, with `steps_left` env steps left among them (a resumed
    /// job's from its checkpoint); bars on a terminal, plain lines otherwise.
    pub fn new(total: u64, slots: usize, steps_left: u64) -> Progress {
        Self::drawn_to(total, slots, steps_left, std::io::stderr().is_terminal().then(ProgressDrawTarget::stderr))
    }

    /// Bars drawn to `target` (none: plain lines only).
    fn drawn_to(total: u64, slots: usize, steps_left: u64, target: Option<ProgressDrawTarget>) -> Progress {
        let bars = target.map(|target| {
            let multi = MultiProgress::with_draw_target(target);
            let overall = multi.add(ProgressBar::new(total));
            // The ETA is lierl's, in env steps (`eta_seconds`): indicatif's counts finished jobs, and reads
            // 0 s after a resume while the resumed jobs are still half to run.
            overall.set_style(ProgressStyle::with_template("{bar:30.cyan/blue} {pos}/{len} jobs  {msg}").expect("a valid template"));
            overall.enable_steady_tick(Duration::from_millis(500));
            let workers = (0..slots)
                .map(|_| {
                    let bar = multi.add(ProgressBar::new_spinner());
                    bar.set_style(ProgressStyle::with_template("  {spinner} {msg}").expect("a valid template"));
                    bar
                })
                .collect();
            (multi, overall, workers)
        });
        let inner = Inner {
            bars,
            slots: (0..slots).map(|_| SlotState::default()).collect(),
            total,
            done: 0,
            failed: 0,
            running: 0,
            steps_left,
            advanced: 0,
            started: std::time::Instant::now(),
        };
        let progress = Progress(Arc::new(Mutex::new(inner)));
        progress.0.lock().unwrap().redraw_overall();
        progress
    }

    /// How many worker lines it shows.
    pub fn lines(&self) -> usize {
        self.0.lock().unwrap().slots.len()
    }

    /// `grid`: the name of the job's grid where the display follows several (a queue), so that
    /// each line says which grid its job is of.
    pub fn job_started(&self, slot: usize, job: &Job, grid: Option<&str>) {
        let mut inner = self.0.lock().unwrap();
        inner.running += 1;
        inner.slots[slot] = SlotState { label: format!("{} [{}]", label(job, grid), job.job_id), total_steps: job.total_steps, ..Default::default() };
        inner.redraw_slot(slot);
        inner.redraw_overall();
        if inner.bars.is_none() {
            crate::errln!("start  {} [{}]", label(job, grid), job.job_id);
        }
    }

    pub fn worker_event(&self, slot: usize, event: WorkerEvent) {
        let mut inner = self.0.lock().unwrap();
        let state = &mut inner.slots[slot];
        // The env steps this report adds to the run's, counted once per step.
        let advanced = match &event {
            WorkerEvent::Progress { env_steps, .. } | WorkerEvent::Eval { env_steps, .. } => {
                let added = state.counted.map_or(0, |c| env_steps.saturating_sub(c));
                state.counted = Some(state.counted.map_or(*env_steps, |c| c.max(*env_steps)));
                added
            }
            _ => 0,
        };
        inner.advanced += advanced;
        let state = &mut inner.slots[slot];
        match event {
            WorkerEvent::Start { total_steps } => state.total_steps = total_steps,
            WorkerEvent::Progress { env_steps, total_steps } => {
                state.env_steps = env_steps;
                state.total_steps = total_steps;
            }
            WorkerEvent::Eval { env_steps, success_rate } => {
                state.env_steps = env_steps;
                state.success_rate = Some(success_rate);
                if inner.bars.is_none() {
                    crate::errln!("eval   {} at {} steps: success rate {:.3}", inner.slots[slot].label, env_steps, success_rate);
                }
            }
            WorkerEvent::Warning { message } => {
                let line = format!("warning {}: {message}", inner.slots[slot].label);
                inner.println(&line);
            }
            WorkerEvent::Done => {}
        }
        inner.redraw_slot(slot);
        inner.redraw_overall();
    }

    /// A line of its own above the bars (or a plain line).
    pub fn println(&self, line: &str) {
        self.0.lock().unwrap().println(line);
    }

    pub fn job_retrying(&self, job: &Job, failure: &Failure, grid: Option<&str>) {
        let line = format!("retry  {} [{}] after {} (attempt {})", label(job, grid), job.job_id, failure.exit, failure.attempts);
        self.0.lock().unwrap().println(&line);
    }

    pub fn job_finished(&self, slot: usize, outcome: &Outcome, grid: Option<&str>) {
        let mut inner = self.0.lock().unwrap();
        inner.running -= 1;
        let line = match &outcome.failure {
            None => {
                inner.done += 1;
                format!("done   {} [{}] in {:.1} s", label(&outcome.job, grid), outcome.job.job_id, outcome.seconds)
            }
            Some(f) => {
                inner.failed += 1;
                format!("FAILED {} [{}]: {} after {} attempt(s)", label(&outcome.job, grid), outcome.job.job_id, f.exit, f.attempts)
            }
        };
        inner.slots[slot] = SlotState { label: "idle".into(), ..Default::default() };
        inner.redraw_slot(slot);
        inner.redraw_overall();
        inner.print_finished(&line);
    }

    /// A job that finished without ever having a display line (the Slurm backend follows more
    /// jobs than it has lines).
    pub fn job_finished_elsewhere(&self, outcome: &Outcome, grid: Option<&str>) {
        let mut inner = self.0.lock().unwrap();
        let line = match &outcome.failure {
            None => {
                inner.done += 1;
                format!("done   {} [{}]", label(&outcome.job, grid), outcome.job.job_id)
            }
            Some(f) => {
                inner.failed += 1;
                format!("FAILED {} [{}]: {}", label(&outcome.job, grid), outcome.job.job_id, f.exit)
            }
        };
        inner.redraw_overall();
        inner.print_finished(&line);
    }

    pub fn finish(&self) {
        let inner = self.0.lock().unwrap();
        if let Some((_, overall, workers)) = &inner.bars {
            for bar in workers {
                bar.finish_and_clear();
            }
            // Left where it is: a sweep stopped part-way must not show as complete (`finish` would
            // draw the bar full).
            overall.abandon();
        }
    }
}

/// A job as its lines name it: "direct tangent→rm s0", after its grid's name where there are several.
fn label(job: &Job, grid: Option<&str>) -> String {
    match grid {
        Some(grid) => format!("{grid}: {}", job.label()),
        None => job.label(),
    }
}

impl Inner {
    /// A line of its own above the bars (or a plain line), under the lock already held.
    fn println(&self, line: &str) {
        match &self.bars {
            Some((multi, ..)) => {
                let _ = multi.println(line);
            }
            None => crate::errln!("{line}"),
        }
    }

    /// A finished job's line above the bars (advancing the overall bar), or a plain counted line.
    fn print_finished(&self, line: &str) {
        match &self.bars {
            Some((multi, overall, _)) => {
                let _ = multi.println(line);
                overall.inc(1);
            }
            None => {
                let eta = eta_seconds(self.steps_left, self.advanced, self.started.elapsed().as_secs_f64())
                    .filter(|_| self.done + self.failed < self.total)
                    .map_or(String::new(), |s| format!(" (ETA {} for the rest at this run's pace)", crate::text::human(s)));
                crate::errln!("[{}/{}] {line}{eta}", self.done + self.failed, self.total)
            }
        }
    }

    /// "3 done, 2 running, 0 failed, ETA 41.2 min": the ETA from the env steps left at the pace so far.
    fn overall_message(&self) -> String {
        let eta = eta_seconds(self.steps_left, self.advanced, self.started.elapsed().as_secs_f64())
            .map_or(String::new(), |s| format!(", ETA {}", crate::text::human(s)));
        format!("{} done, {} running, {} failed{eta}", self.done, self.running, self.failed)
    }

    fn redraw_overall(&self) {
        if let Some((_, overall, _)) = &self.bars {
            overall.set_message(self.overall_message());
        }
    }

    fn redraw_slot(&self, slot: usize) {
        if let Some((_, _, workers)) = &self.bars {
            let s = &self.slots[slot];
            let success = s.success_rate.map(|r| format!(", success {r:.2}")).unwrap_or_default();
            let steps = if s.total_steps > 0 { format!(": {}/{} steps{success}", s.env_steps, s.total_steps) } else { String::new() };
            workers[slot].set_message(format!("{}{steps}", s.label));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_counts_the_steps_left_of_resumed_jobs_at_the_pace_so_far() {
        assert_eq!(eta_seconds(1000, 0, 30.0), None, "no pace yet");
        assert_eq!(eta_seconds(1000, 100, 0.5), None, "too early");
        assert_eq!(eta_seconds(1000, 250, 10.0), Some(30.0));
        // Two jobs resumed at 100,000 of 200,000 steps: 200,000 left. Their first reports (from the
        // checkpoints) count nothing; 20,000 steps in 1 s after, 180,000 remain at that pace.
        let progress = Progress::drawn_to(2, 2, 200_000, Some(ProgressDrawTarget::hidden()));
        for slot in 0..2 {
            progress.worker_event(slot, WorkerEvent::Progress { env_steps: 100_000, total_steps: 200_000 });
        }
        assert_eq!(progress.0.lock().unwrap().advanced, 0);
        for slot in 0..2 {
            progress.worker_event(slot, WorkerEvent::Eval { env_steps: 110_000, success_rate: 0.5 });
            progress.worker_event(slot, WorkerEvent::Progress { env_steps: 110_000, total_steps: 200_000 });
        }
        let mut inner = progress.0.lock().unwrap();
        assert_eq!(inner.advanced, 20_000, "each step once");
        inner.started = std::time::Instant::now() - Duration::from_secs(1);
        let message = inner.overall_message();
        assert!(message.starts_with("0 done, 0 running, 0 failed, ETA "), "{message}");
        let eta = eta_seconds(inner.steps_left, inner.advanced, inner.started.elapsed().as_secs_f64()).unwrap();
        assert!((eta - 9.0).abs() < 0.1, "{eta}");
    }

    #[test]
    fn a_stopped_sweeps_bar_stays_where_it_was() {
        let progress = Progress::drawn_to(4, 1, 0, Some(ProgressDrawTarget::hidden()));
        progress.0.lock().unwrap().bars.as_ref().unwrap().1.inc(1); // one of four jobs done
        progress.finish();
        let inner = progress.0.lock().unwrap();
        let (_, overall, _) = inner.bars.as_ref().unwrap();
        assert_eq!((overall.position(), overall.length()), (1, Some(4)));
    }
}
