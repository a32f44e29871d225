//! The local backend: runs jobs on this machine as worker processes, each pinned to its own set of
//! cores, and reports them as they go.
//!
//! ⌊cores / cores_per_worker⌋ slots (at least one) each own a disjoint core set; a slot takes the next
//! job of the queue (the parts handed over together, one grid's jobs after the other's, so that no
//! worker waits at a grid's end while another still runs), starts the worker with its CPU affinity set before the worker's Python starts (so torch sizes
//! its thread pool from it) and the thread variables exported to match, reads the worker's progress
//! lines, and keeps its stdout and stderr beside the job. A job that fails is retried up to
//! `retries` times (not when the worker rejected the job file), then recorded as failed with the tail
//! of its stderr; other jobs go on unless `fail_fast`.
//!
//! A stop request (Ctrl-C, SIGTERM: `Children::terminate`) stops: no job starts after it, no
//! worker that lierl signalled is retried or recorded as failed (its checkpoint stays; the next
//! `lierl run` continues it), and lierl exits as soon as the workers have.
//!
//! Worker output is read as bytes: every byte goes to the job's log as it comes (output that is
//! not UTF-8 too), lines are decoded lossily for the progress protocol and the stderr tail, and
//! what is kept of a line is capped (`MAX_LINE_BYTES`), so no output stops the reading or grows
//! lierl's memory.

use std::collections::VecDeque;
use std::path::Path;
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncWriteExt, BufReader};
use tokio::process::Command;

use super::progress::WorkerEvent;
use super::{Backend, BoxFuture, Capabilities, Event, Events, Held, Options, Outcome, Part, Stopped};
use crate::job::Job;
use crate::store::{self, Failure};

/// Cores pinned to each worker unless `--cores-per-worker` says otherwise: one. Measured on this
/// 2-core machine (python_workers/benchmarks/results/intel-avx512-amx/packing.md, task A at the authors' settings, idle):
/// two 1-core workers run 1.21× the jobs per hour of one 2-core worker in float32 and 1.44× in
/// bfloat16 — torch uses one core better than two at these sizes.
pub const DEFAULT_CORES_PER_WORKER: usize = 1;

/// How long a stop request waits for the workers to write their checkpoints and exit (a paper-scale
/// worker finishes its training interval and pickles a replay buffer of ~50 MB: seconds idle, more
/// beside other work; one cut short resumes from its previous periodic checkpoint, up to 32,000 env
/// steps earlier). A second Ctrl-C or SIGTERM stops them at once.
pub const STOP_GRACE: Duration = Duration::from_secs(90);

/// What a job stopped by a stop request ends as (never recorded: it is continued, not failed).
const STOPPED: &str = "stopped on request";

/// Exit status with which the worker rejects a job file; retrying cannot help.
pub const WORKER_BAD_JOB: i32 = 2;
/// What is kept of one line of worker output for parsing and the stderr tail (the log keeps all).
pub use store::MAX_LINE_BYTES;

/// How the local backend runs jobs: on which cores, how often a failed job is tried again, whether
/// the first failure stops the sweep, and each job's time limit.
#[derive(Clone)]
pub struct Rules {
    pub slots: Vec<Vec<usize>>,
    pub retries: u32,
    pub fail_fast: bool,
    pub timeout: Option<Duration>,
    /// The time budget (see `Options::deadline`): a slot takes the first job whose estimate (its
    /// part's `estimate`) fits what is left of it, and none once it has passed.
    pub deadline: Option<tokio::time::Instant>,
}

impl Rules {
    /// The next job a slot takes from `queue` (each job with the index of its part): the first, or
    /// under a time budget the first whose estimate fits the time left (one without an estimate
    /// always does, while time is left).
    fn next(&self, queue: &mut VecDeque<(usize, Job)>, parts: &[Part]) -> Option<(usize, Job)> {
        let Some(deadline) = self.deadline else { return queue.pop_front() };
        let left = deadline.saturating_duration_since(tokio::time::Instant::now()).as_secs_f64();
        let mut estimates = vec![None; queue.len()];
        for (k, part) in parts.iter().enumerate() {
            let Some(estimate) = &part.estimate else { continue };
            let at: Vec<usize> = (0..queue.len()).filter(|&i| queue[i].0 == k).collect();
            if at.is_empty() {
                continue;
            }
            let seconds = estimate(&at.iter().map(|&i| &queue[i].1).collect::<Vec<_>>());
            for (i, s) in at.into_iter().zip(seconds) {
                estimates[i] = s;
            }
        }
        let at = estimates.into_iter().position(|seconds| super::fits(seconds, left))?;
        queue.remove(at)
    }
}

/// The local backend (see the module's header).
pub struct Local {
    options: Options,
    children: Children,
}

impl Local {
    pub fn new(options: &Options) -> Local {
        Local { options: options.clone(), children: Children::default() }
    }

    fn slots(&self, jobs: usize) -> Vec<Vec<usize>> {
        let slots = core_slots(&available_cores(), self.options.cores_per_worker, self.options.workers);
        slots.into_iter().take(jobs.max(1)).collect()
    }
}

impl Backend for Local {
    fn kind(&self) -> super::Kind {
        super::Kind::Local
    }

    /// A second `lierl run` on the same results is refused by the sweep's lock, so nothing is held.
    fn held(&self, _results: &Path) -> anyhow::Result<std::collections::BTreeMap<String, Held>> {
        Ok(Default::default())
    }

    /// The parts run as one queue: a free worker takes the next job, the next grid's once every job
    /// of this one has started.
    fn submit(&mut self, parts: &[Part], events: &Events) -> anyhow::Result<Vec<String>> {
        let jobs: usize = parts.iter().map(|p| p.jobs.len()).sum();
        let slots = self.slots(jobs);
        let grids = parts.iter().filter(|p| !p.jobs.is_empty()).count();
        let line = format!(
            "running {jobs} job(s){} on {} worker(s), cores {}",
            if grids > 1 { format!(" of {grids} grids, one after the other") } else { String::new() },
            slots.len(),
            slots.iter().map(|s| format!("{s:?}")).collect::<Vec<_>>().join(" ")
        );
        let rules = Rules {
            slots,
            retries: self.options.retries,
            fail_fast: self.options.fail_fast,
            timeout: self.options.timeout,
            deadline: self.options.deadline,
        };
        tokio::spawn(run(parts.to_vec(), rules, events.clone(), self.children.clone()));
        Ok(vec![line])
    }

    fn follows_by_default(&self) -> bool {
        true
    }

    /// The workers are this process's children on this machine's cores: everything that needs
    /// them here (the time budget, the worker check, this CPU's rates, one queue across grids).
    fn capabilities(&self) -> Capabilities {
        Capabilities { time_budget: true, workers_here: true, estimates: true, joins_grids: true, time_limit: "--timeout" }
    }

    /// The jobs report themselves as they run (`submit`); there is nothing else to follow.
    fn follow(&mut self, _parts: &[Part], _events: Events) {}

    fn stop(&mut self) -> BoxFuture<'_, Stopped> {
        Box::pin(async move {
            self.children.terminate(STOP_GRACE).await;
            Stopped { code: 130, message: "interrupted: the running workers were stopped; run the same command again to resume".into() }
        })
    }

    fn cancel(&self, results: &Path) -> anyhow::Result<Option<String>> {
        anyhow::bail!(
            "{} has no Slurm submissions (only sweeps run with --backend slurm can be cancelled; stop a local `lierl run` with Ctrl-C)",
            results.display()
        )
    }

    fn again(&self) -> &'static str {
        "run the same command again to retry what failed; finished jobs are kept"
    }

    fn display_lines(&self, parts: &[Part]) -> usize {
        self.slots(parts.iter().map(|p| p.jobs.len()).sum()).len()
    }
}

/// The process ids of the running workers and whether a stop was requested, so an interrupted
/// sweep stops them cleanly and starts nothing more.
#[derive(Debug, Clone, Default)]
pub struct Children {
    pids: Arc<Mutex<std::collections::BTreeSet<u32>>>,
    stopping: Arc<AtomicBool>,
}

fn sigterm(pid: u32) {
    // SAFETY: kill(2) with a pid we started; at worst the process has already exited.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) };
}

impl Children {
    /// Whether a stop was requested: nothing starts or is retried after it.
    pub fn stopping(&self) -> bool {
        self.stopping.load(Ordering::SeqCst)
    }

    /// A worker that has just started; one that started as a stop was requested is stopped too
    /// (under the same lock as `terminate`, so no worker slips between the two).
    fn register(&self, pid: u32) {
        let mut pids = self.pids.lock().unwrap();
        pids.insert(pid);
        if self.stopping() {
            sigterm(pid);
        }
    }

    fn unregister(&self, pid: u32) {
        self.pids.lock().unwrap().remove(&pid);
    }

    /// Stop: no new job or retry from now on; SIGTERM every running worker (it checkpoints at the
    /// end of its training interval and exits), then wait until they have all exited, at most
    /// `grace`, or until a second stop signal (the caller's runtime drop SIGKILLs whatever is left).
    /// Past two seconds it says what it waits for. Checkpoints stay on disk.
    pub async fn terminate(&self, grace: Duration) {
        use tokio::signal::unix::{signal, SignalKind};
        // Listening before the workers are signalled, so that a second Ctrl-C is never missed.
        let (interrupt, term) = (signal(SignalKind::interrupt()), signal(SignalKind::terminate()));
        let pids: Vec<u32> = {
            let pids = self.pids.lock().unwrap();
            self.stopping.store(true, Ordering::SeqCst);
            pids.iter().copied().collect()
        };
        pids.into_iter().for_each(sigterm);
        let again = async {
            match (interrupt, term) {
                (Ok(mut interrupt), Ok(mut term)) => tokio::select! {
                    _ = interrupt.recv() => {}
                    _ = term.recv() => {}
                },
                _ => std::future::pending::<()>().await,
            }
        };
        let exited = async {
            let start = Instant::now();
            let mut told = false;
            loop {
                let left = self.pids.lock().unwrap().len();
                if left == 0 {
                    break;
                }
                if !told && start.elapsed() > Duration::from_secs(2) {
                    told = true;
                    crate::errln!(
                        "waiting up to {} s for {left} worker(s) to write their checkpoints (Ctrl-C again stops them now; \
                         they then resume from their previous checkpoint)",
                        grace.as_secs()
                    );
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        };
        tokio::select! {
            _ = exited => {}
            _ = tokio::time::sleep(grace) => {}
            _ = again => {}
        }
    }
}

/// Read `reader` to its end: every byte into the file `log` as it comes, and each line (decoded
/// lossily, cut at `MAX_LINE_BYTES`) to `on_line`; a last line without a newline counts.
async fn pump<R: AsyncRead + Unpin>(reader: R, log: &Path, mut on_line: impl FnMut(String)) {
    let mut log = tokio::fs::OpenOptions::new().create(true).append(true).open(log).await.ok();
    let mut reader = BufReader::new(reader);
    let mut line: Vec<u8> = Vec::new();
    loop {
        let chunk = match reader.fill_buf().await {
            Ok(chunk) if !chunk.is_empty() => chunk,
            _ => break,
        };
        let n = chunk.len();
        if let Some(file) = log.as_mut() {
            let _ = file.write_all(chunk).await;
        }
        for &b in chunk {
            if b == b'\n' {
                on_line(String::from_utf8_lossy(&line).into_owned());
                line.clear();
            } else if line.len() < MAX_LINE_BYTES {
                line.push(b);
            }
        }
        reader.consume(n);
    }
    if !line.is_empty() {
        on_line(String::from_utf8_lossy(&line).into_owned());
    }
}

/// The CPUs this process may run on.
pub fn available_cores() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity fills it for the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return (0..std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).collect();
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
    }
}

/// Whether this machine's CPU multiplies bfloat16 matrices in hardware (AMX-BF16 or AVX512-BF16, from
/// /proc/cpuinfo's flags); None where that cannot be read. Without them torch emulates bfloat16, which
/// makes `update_precision = "bfloat16"` slower than float32 instead of ~3× faster (measured on an
/// AVX2-only AMD EPYC: a 4,096 × 256 × 256 product 342 ms in bfloat16 against 28 ms in float32), and
/// without AVX-512 oneDNN cannot run the worker's fused bfloat16 trunks at all (the worker refuses).
pub fn native_bfloat16() -> Option<bool> {
    native_bfloat16_in(&std::fs::read_to_string("/proc/cpuinfo").ok()?)
}

pub fn native_bfloat16_in(cpuinfo: &str) -> Option<bool> {
    let flags = cpuinfo_field(cpuinfo, "flags")?;
    Some(flags.split_whitespace().any(|f| f == "amx_bf16" || f == "avx512_bf16"))
}

/// This machine's CPU model as the worker records it in result.json (`machine.cpu_model`: the first
/// "model name" of /proc/cpuinfo, its whitespace collapsed); None where it cannot be read. Estimates
/// measured on one CPU model do not carry over to another (a task-A run took ~3.5× as long on an
/// AVX2-only AMD EPYC as on the AMX Xeon), so `plan` and `run --time-budget` prefer this one's jobs.
pub fn cpu_model() -> Option<String> {
    cpu_model_in(&std::fs::read_to_string("/proc/cpuinfo").ok()?)
}

pub fn cpu_model_in(cpuinfo: &str) -> Option<String> {
    let model = cpuinfo_field(cpuinfo, "model name")?.split_whitespace().collect::<Vec<_>>().join(" ");
    (!model.is_empty() && model != "unknown").then_some(model)
}

/// The value of the first `key: value` line of /proc/cpuinfo's text with this key.
fn cpuinfo_field<'a>(cpuinfo: &'a str, key: &str) -> Option<&'a str> {
    cpuinfo.lines().find_map(|line| {
        let (k, value) = line.split_once(':')?;
        (k.trim() == key).then_some(value)
    })
}

/// Split the cores into slots of `per_worker` (a machine with fewer cores gets one slot of all).
pub fn core_slots(cores: &[usize], per_worker: usize, workers: Option<usize>) -> Vec<Vec<usize>> {
    let per_worker = per_worker.max(1);
    let mut slots: Vec<Vec<usize>> = cores.chunks(per_worker).filter(|c| c.len() == per_worker).map(|c| c.to_vec()).collect();
    if slots.is_empty() {
        slots.push(cores.to_vec());
    }
    if let Some(n) = workers {
        // More workers than core sets share them round-robin (the user asked for it).
        let base = slots.clone();
        slots = (0..n.max(1)).map(|i| base[i % base.len()].clone()).collect();
    }
    slots
}

/// What a worker's process runs between fork and exec: its CPU mask set to `cores`, and its life
/// tied to lierl's. Only async-signal-safe calls (sched_setaffinity, prctl).
pub fn pin_hook(cores: &[usize]) -> impl FnMut() -> std::io::Result<()> + Send + Sync + 'static {
    let cores = cores.to_vec();
    move || {
        // SAFETY: a zeroed cpu_set_t is its empty set; CPU_SET, sched_setaffinity and prctl touch
        // only it and this process.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &cores {
                libc::CPU_SET(c, &mut set);
            }
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // If lierl itself dies (even by SIGKILL), the kernel kills the worker: no orphans.
            // lierl runs its async runtime on the main thread, so "parent thread" is the process.
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(())
    }
}

fn pin(command: &mut Command, cores: &[usize]) {
    // SAFETY: the hook makes only async-signal-safe calls between fork and exec.
    unsafe {
        command.pre_exec(pin_hook(cores));
    }
}

async fn run_once(part: usize, job: &Job, job_file: &Path, cores: &[usize], launch: &super::Launch, timeout: Option<Duration>, events: &Events, children: &Children) -> Result<(), Failure> {
    let dir = job_file.parent().expect("a job file has a directory").to_owned();
    let failure = |exit: String, tail: String| Failure { job_id: job.job_id.clone(), attempts: 0, exit, stderr_tail: tail };
    let threads = cores.len().to_string();
    let mut command = Command::new(&launch.command[0]);
    command
        .args(&launch.command[1..])
        .arg("--job")
        .arg(job_file)
        .env("OMP_NUM_THREADS", &threads)
        .env("MKL_NUM_THREADS", &threads)
        .env("OPENBLAS_NUM_THREADS", &threads)
        .env("PYTHONUNBUFFERED", "1")
        .env("LIERL_CORES", cores.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(","))
        .envs(store::build_env())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true)
        // Its own process group: a terminal's Ctrl-C (SIGINT to the foreground group) reaches lierl
        // alone, which asks the worker to checkpoint (SIGTERM) instead of the worker dying of it; and
        // whatever the worker leaves behind can be killed with it (`kill_group`).
        .process_group(0);
    pin(&mut command, cores);
    let mut child = command
        .spawn()
        .map_err(|e| failure(format!("could not start {:?}: {e}", launch.command[0]), String::new()))?;
    let pid = child.id().unwrap_or(0);
    children.register(pid);
    let _ = store::write_running(job, &dir, pid, cores);

    let stdout = child.stdout.take().expect("piped");
    let stderr = child.stderr.take().expect("piped");
    let out_log = dir.join("stdout.log");
    let err_log = dir.join("stderr.log");
    let events_out = events.clone();
    let job_id = job.job_id.clone();
    let read_stdout = async move {
        pump(stdout, &out_log, |line| {
            if let Some(event) = WorkerEvent::parse(&line, &job_id) {
                let _ = events_out.send(Event::Worker { part, job_id: job_id.clone(), event });
            }
        })
        .await
    };
    let read_stderr = async move {
        let mut tail: VecDeque<String> = VecDeque::new();
        pump(stderr, &err_log, |line| {
            if tail.len() == store::STDERR_TAIL_LINES {
                tail.pop_front();
            }
            tail.push_back(line);
        })
        .await;
        tail.into_iter().collect::<Vec<_>>().join("\n")
    };
    let wait = async {
        let exited = async {
            let status = child.wait().await;
            // The worker has exited: a process it left in its group (one holding its pipes open)
            // is killed now, so the pipes close and nothing outlives its job.
            kill_group(pid);
            status
        };
        let ((_, tail), status) = tokio::join!(async { tokio::join!(read_stdout, read_stderr) }, exited);
        (tail, status)
    };
    let (tail, status) = match timeout {
        Some(limit) => match tokio::time::timeout(limit, wait).await {
            Ok(done) => done,
            Err(_) => {
                kill_group(pid);
                children.unregister(pid);
                let _ = std::fs::remove_file(dir.join(store::RUNNING_FILE));
                let tail = store::stderr_tail(&dir);
                return Err(failure(format!("timed out after {} s", limit.as_secs()), tail));
            }
        },
        None => wait.await,
    };
    children.unregister(pid);
    let _ = std::fs::remove_file(dir.join(store::RUNNING_FILE));
    let status = status.map_err(|e| failure(format!("could not wait for the worker: {e}"), tail.clone()))?;
    if !status.success() {
        use std::os::unix::process::ExitStatusExt;
        let exit = match (status.code(), status.signal()) {
            (Some(code), _) => format!("exit code {code}"),
            (None, Some(sig)) => format!("killed by signal {sig}"),
            _ => "unknown exit".into(),
        };
        return Err(failure(exit, tail));
    }
    // The one finished rule (`store::finished`), as status and report apply it: a DONE beside
    // metrics that do not hold up is no result.
    match store::finished(&dir) {
        store::Finished::Done(_) => Ok(()),
        store::Finished::Damaged(what) => Err(failure(format!("exit code 0 but its result is damaged: {what}"), tail)),
        store::Finished::No => Err(failure("exit code 0 but no DONE marker for this job id".into(), tail)),
    }
}

/// SIGKILL to the process group of a worker (its pid: it leads its own group).
fn kill_group(pid: u32) {
    if pid > 0 {
        // SAFETY: killpg(2) of a group we created; at worst it is already empty.
        unsafe { libc::killpg(pid as libc::pid_t, libc::SIGKILL) };
    }
}

/// Whether the job's directory holds a finished result by the one rule: what a worker that failed,
/// timed out or was stopped after writing it leaves, which is kept, never run again.
fn is_finished(job: &Job, results: &Path) -> bool {
    matches!(store::finished(&job.dir(results)), store::Finished::Done(_))
}

/// Run the parts' jobs on this machine by `rules`, as one queue in order (each into its part's
/// results with its part's worker); reports every start, progress line, retry and outcome to
/// `events` (an outcome for each job that was started) and returns when they have all ended.
pub async fn run(parts: Vec<Part>, rules: Rules, events: Events, children: Children) {
    let queue: VecDeque<(usize, Job)> = parts.iter().enumerate().flat_map(|(k, p)| p.jobs.iter().map(move |j| (k, j.clone()))).collect();
    let queue = Arc::new(Mutex::new(queue));
    let parts = Arc::new(parts);
    let stop = Arc::new(AtomicBool::new(false));
    let mut handles = Vec::new();
    for cores in rules.slots.clone() {
        let (queue, stop, rules, parts) = (queue.clone(), stop.clone(), rules.clone(), parts.clone());
        let (events, children) = (events.clone(), children.clone());
        handles.push(tokio::spawn(async move {
            loop {
                if stop.load(Ordering::SeqCst) || children.stopping() {
                    break;
                }
                let Some((part, job)) = rules.next(&mut queue.lock().unwrap(), &parts) else { break };
                let (results, launch) = (&parts[part].grid.results, &parts[part].launch);
                let start = Instant::now();
                let started = store::now();
                let _ = events.send(Event::Started { part, job: job.clone() });
                let mut attempts = 0;
                let failure = loop {
                    // A finished job is never started again (a retry after a worker that died past
                    // its DONE would truncate the result).
                    if is_finished(&job, results) {
                        break None;
                    }
                    attempts += 1;
                    let result = match store::prepare(&job, results) {
                        Ok(path) => {
                            store::clear_failure(&job, results);
                            run_once(part, &job, &path, &cores, launch, rules.timeout, &events, &children).await
                        }
                        Err(e) => Err(Failure { job_id: job.job_id.clone(), attempts, exit: e.to_string(), stderr_tail: String::new() }),
                    };
                    match result {
                        Ok(()) => break None,
                        // Finished before it failed, timed out or was stopped: a result, kept.
                        Err(_) if is_finished(&job, results) => break None,
                        // Stopped on request (lierl signalled it): neither retried nor a failure.
                        Err(_) if children.stopping() => break Some(Failure {
                            job_id: job.job_id.clone(),
                            attempts,
                            exit: STOPPED.into(),
                            stderr_tail: String::new(),
                        }),
                        Err(mut f) => {
                            f.attempts = attempts;
                            let bad_job = f.exit == format!("exit code {WORKER_BAD_JOB}");
                            if bad_job || attempts > rules.retries {
                                let _ = store::record_failure(&job, results, &f);
                                break Some(f);
                            }
                            let _ = events.send(Event::Retrying { part, job: job.clone(), failure: f });
                        }
                    }
                };
                if failure.as_ref().is_some_and(|f| f.exit == STOPPED) {
                    break; // interrupted: the next `lierl run` continues it from its checkpoint
                }
                let record = store::JobProvenance {
                    cores: cores.clone(),
                    finished: Some(store::now()),
                    ..store::JobProvenance::new(&job, &launch.provenance, "local", attempts, started)
                };
                let _ = store::write_job_provenance(&job, results, &record);
                if failure.is_some() && rules.fail_fast {
                    stop.store(true, Ordering::SeqCst);
                }
                let _ = events.send(Event::Finished(Outcome { part, job, failure, seconds: start.elapsed().as_secs_f64() }));
            }
        }));
    }
    for handle in handles {
        let _ = handle.await;
    }
}

#[cfg(test)]
mod tests {
    use super::{cpu_model_in, native_bfloat16_in};

    /// Under a time budget a free worker takes the queue's first job that fits, each job estimated by
    /// its own grid's estimate: a later grid's short job goes before an earlier grid's long one.
    #[test]
    fn under_a_budget_each_job_is_estimated_by_its_own_grid() {
        use super::super::{Estimate, Launch, Part};
        use std::collections::VecDeque;
        let grid = |name: &str, seconds: f64| {
            let text = format!("name = \"{name}\"\nresults = \"/tmp/{name}\"\nstate_reprs = [\"tangent\"]\naction_reprs = [\"tangent\", \"rm\"]\n[[tasks]]\nname = \"direct\"\n");
            let grid = crate::grid::Grid::parse(std::path::Path::new("g.toml"), text).unwrap();
            let estimate: Estimate = std::sync::Arc::new(move |jobs: &[&crate::job::Job]| vec![Some(seconds); jobs.len()]);
            let launch = Launch { command: vec!["true".into()], provenance: crate::store::Provenance::here() };
            Part { jobs: grid.jobs.clone(), grid, held: Vec::new(), launch, estimate: Some(estimate) }
        };
        let parts = vec![grid("long", 100.0), grid("short", 10.0)];
        let mut queue: VecDeque<(usize, crate::job::Job)> =
            parts.iter().enumerate().flat_map(|(k, p)| p.jobs.iter().map(move |j| (k, j.clone()))).collect();
        let rules = |left: f64| super::Rules {
            slots: vec![vec![0]],
            retries: 0,
            fail_fast: false,
            timeout: None,
            deadline: Some(tokio::time::Instant::now() + std::time::Duration::from_secs_f64(left)),
        };
        let in_budget = |left: f64, queue: &mut VecDeque<(usize, crate::job::Job)>| rules(left).next(queue, &parts).map(|(k, j)| (k, j.job_id));
        // Time for everything: the queue's order.
        assert_eq!(in_budget(1000.0, &mut queue.clone()), Some((0, parts[0].jobs[0].job_id.clone())));
        // 50 s left: the long grid's jobs are passed over, the short grid's first is taken.
        assert_eq!(in_budget(50.0, &mut queue), Some((1, parts[1].jobs[0].job_id.clone())));
        assert_eq!(in_budget(50.0, &mut queue), Some((1, parts[1].jobs[1].job_id.clone())));
        assert_eq!(in_budget(50.0, &mut queue), None, "only the long jobs are left");
        assert_eq!(queue.len(), 2);
        // No budget: the first job, whatever its estimate.
        let unlimited = super::Rules { deadline: None, ..rules(0.0) };
        assert_eq!(unlimited.next(&mut queue, &parts).map(|(k, _)| k), Some(0));
    }

    #[test]
    fn bfloat16_units_are_read_from_the_cpu_flags() {
        let epyc = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse avx avx2 fma sha_ni\n";
        let xeon = "processor\t: 0\nmodel name\t: Intel Xeon\nflags\t\t: fpu avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n";
        let zen4 = "flags\t\t: avx2 avx512f avx512_bf16\n";
        assert_eq!(native_bfloat16_in(epyc), Some(false));
        assert_eq!(native_bfloat16_in(xeon), Some(true));
        assert_eq!(native_bfloat16_in(zen4), Some(true));
        assert_eq!(native_bfloat16_in("processor\t: 0\n"), None, "no flags line: unknown, not a warning");
        // A flag that only starts like one is not it.
        assert_eq!(native_bfloat16_in("flags\t: amx_bf16x avx512_bf16_extra\n"), Some(false));
    }

    /// The model as the worker writes it (lierl_worker.provenance.cpu): the first "model name", its
    /// whitespace collapsed, so that a result's model and this machine's compare as strings.
    #[test]
    fn the_cpu_model_is_read_as_the_worker_records_it() {
        let two = "processor\t: 0\nmodel name\t: Intel(R) Xeon(R)  Platinum 8481C CPU @ 2.70GHz \nflags\t: avx2\n\
                   processor\t: 1\nmodel name\t: Something Else\n";
        assert_eq!(cpu_model_in(two).as_deref(), Some("Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz"));
        assert_eq!(cpu_model_in("processor\t: 0\nflags\t: avx2\n"), None);
        assert_eq!(cpu_model_in("model name\t:   \n"), None);
    }
}
