//! `lierl eval`: a finished job's saved policy re-evaluated by the worker (`python -m lierl_worker
//! eval`, its own evaluation), pinned to as many cores as the run had torch threads; by default the
//! final policy at the run's own seed, checked against the job's last evaluation row.

use std::os::unix::process::CommandExt;
use std::process::ExitCode;

use anyhow::{anyhow, Context};

use lierl::backend::{self, local};

use super::*;
use crate::cli::*;

/// The worker's answer (policy.py `evaluate_saved`).
#[derive(Debug, serde::Deserialize, serde::Serialize)]
struct Evaluated {
    job_id: String,
    policy: String,
    env_steps: u64,
    episodes: u64,
    seed: u64,
    torch_threads: u64,
    success_rate: f64,
    mean_reward: f64,
    mean_final_angle: f64,
}

pub fn eval(args: EvalArgs) -> Result<ExitCode, BadInput> {
    let bad = |e: anyhow::Error| BadInput(e);
    let dir = &args.job_dir;
    let job_file = dir.join(store::JOB_FILE);
    let job: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&job_file).with_context(|| format!("{} holds no job file: give a finished job's directory", dir.display())).map_err(bad)?,
    )
    .with_context(|| format!("{} is not JSON", job_file.display()))
    .map_err(bad)?;
    let store::Finished::Done(id) = store::finished(dir) else {
        return Err(bad(anyhow!("{} is not a finished job (no DONE of its id, or its metrics are not sound): `lierl status` says why", dir.display())));
    };
    // The finished rule has read both files: they read again here, the same way.
    let table = |name: &str| store::read_table(dir, name, &id).map_err(|problem| bad(anyhow!("{}: {problem}", dir.display())));
    let (summary, evals) = (table("summary.csv")?, table("eval.csv")?);
    // As many cores as the run had torch threads: float32 kernels round alike only with the same split.
    let threads = summary.number(0, "torch_threads").map_or(1, |t| t as usize).max(1);
    let available = local::available_cores();
    let cores: Vec<usize> = available.iter().copied().take(threads).collect();
    if cores.len() < threads {
        lierl::errln!("lierl: warning: the run had {threads} torch threads and this process may use {} core(s): the numbers may differ in the last digits", cores.len());
    }
    let python = backend::python(args.python.clone());
    let mut command = std::process::Command::new(&python);
    command.args(["-m", "lierl_worker", "eval", "--job"]).arg(&job_file).args(["--policy", &args.policy]);
    if let Some(n) = args.episodes {
        command.args(["--episodes", &n.to_string()]);
    }
    if let Some(s) = args.seed {
        command.args(["--seed", &s.to_string()]);
    }
    let n = cores.len().to_string();
    command.env("OMP_NUM_THREADS", &n).env("MKL_NUM_THREADS", &n).env("OPENBLAS_NUM_THREADS", &n).stderr(std::process::Stdio::inherit());
    // SAFETY: the hook makes only async-signal-safe calls between fork and exec.
    unsafe {
        command.pre_exec(local::pin_hook(&cores));
    }
    let out = command.output().with_context(|| format!("starting the worker ({})", python.display())).map_err(bad)?;
    if !out.status.success() {
        return Err(bad(anyhow!("the worker could not evaluate {} ({}); its message is above", dir.display(), out.status)));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let result: Evaluated = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .with_context(|| format!("the worker's answer is not its JSON line: {stdout:?}"))
        .map_err(bad)?;
    // The run's own evaluation of this policy: its row of eval.csv, where the evaluation is the run's.
    let runs_own = args.episodes.is_none() && args.seed.is_none();
    let row = (0..evals.len()).rev().find(|&r| evals.number(r, "env_steps") == Some(result.env_steps as f64));
    let same = |column: &str, value: f64| row.and_then(|r| evals.number(r, column)) == Some(value);
    let matches = runs_own.then(|| row.is_some() && same("success_rate", result.success_rate) && same("mean_reward", result.mean_reward) && same("mean_final_angle", result.mean_final_angle));
    if args.json {
        let mut value = serde_json::to_value(&result).expect("serialises");
        value["matches_row"] = serde_json::json!(matches);
        lierl::outln!("{}", serde_json::to_string_pretty(&value).expect("serialises"));
    } else {
        let label = format!("{} {}→{} s{}", job["task"].as_str().unwrap_or("?"), job["state_repr"].as_str().unwrap_or("?"), job["action_repr"].as_str().unwrap_or("?"), job["seed"]);
        lierl::outln!(
            "{label} ({}), policy {} after {} env steps: {} episodes, seed {}, {} torch thread(s)",
            dir.display(),
            result.policy,
            lierl::text::thousands(result.env_steps),
            result.episodes,
            result.seed,
            result.torch_threads
        );
        lierl::outln!("  final success rate      {:.4}", result.success_rate);
        lierl::outln!("  reward per step         {:.4}", result.mean_reward);
        lierl::outln!("  mean final angle        {:.4} rad", result.mean_final_angle);
        let average = evals.numbers("success_rate");
        if !average.is_empty() {
            lierl::outln!(
                "  average success rate    {:.4} (the job's, over its {} evaluations in eval.csv: each evaluated another policy)",
                average.iter().sum::<f64>() / average.len() as f64,
                average.len()
            );
        }
        match (matches, row) {
            (Some(true), _) => lierl::outln!("the job's evaluation row at {} env steps: the same, to the last digit", lierl::text::thousands(result.env_steps)),
            (Some(false), Some(_)) => lierl::outln!("the job's evaluation row at {} env steps DIFFERS (another CPU kind, or a changed worker)", lierl::text::thousands(result.env_steps)),
            (Some(false), None) => lierl::outln!("the run did not evaluate at {} env steps: no row to compare", lierl::text::thousands(result.env_steps)),
            (None, _) => lierl::outln!("(another seed or episode count than the run's: no row to compare)"),
        }
    }
    Ok(if matches == Some(false) && row.is_some() { ExitCode::from(lierl::exit::JOBS_FAILED) } else { ExitCode::SUCCESS })
}
