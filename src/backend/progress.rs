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
}

struct Inner {
    bars: Option<(MultiProgress, ProgressBar, Vec<ProgressBar>)>,
    slots: Vec<SlotState>,
    total: u64,
    done: u64,
    failed: u64,
    running: u64,
}

#[derive(Clone)]
pub struct Progress(Arc<Mutex<Inner>>);

impl Progress {
    /// `total` jobs to run on `slots` workers; bars on a terminal, plain lines otherwise.
    pub fn new(total: u64, slots: usize) -> Progress {
        Self::drawn_to(total, slots, std::io::stderr().is_terminal().then(ProgressDrawTarget::stderr))
    }

    /// Bars drawn to `target` (none: plain lines only).
    fn drawn_to(total: u64, slots: usize, target: Option<ProgressDrawTarget>) -> Progress {
        let bars = target.map(|target| {
            let multi = MultiProgress::with_draw_target(target);
            let overall = multi.add(ProgressBar::new(total));
            overall.set_style(
                ProgressStyle::with_template("{bar:30.cyan/blue} {pos}/{len} jobs  {msg}  ETA {eta}")
                    .expect("a valid template"),
            );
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
        let inner = Inner { bars, slots: (0..slots).map(|_| SlotState::default()).collect(), total, done: 0, failed: 0, running: 0 };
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
            None => crate::errln!("[{}/{}] {line}", self.done + self.failed, self.total),
        }
    }

    fn redraw_overall(&self) {
        if let Some((_, overall, _)) = &self.bars {
            overall.set_message(format!("{} done, {} running, {} failed", self.done, self.running, self.failed));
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
    fn a_stopped_sweeps_bar_stays_where_it_was() {
        let progress = Progress::drawn_to(4, 1, Some(ProgressDrawTarget::hidden()));
        progress.0.lock().unwrap().bars.as_ref().unwrap().1.inc(1); // one of four jobs done
        progress.finish();
        let inner = progress.0.lock().unwrap();
        let (_, overall, _) = inner.bars.as_ref().unwrap();
        assert_eq!((overall.position(), overall.length()), (1, Some(4)));
    }
}
