//! The time table (the paper's Table "Time spent during training"): train and rollout wall seconds
//! per run for each representation used for both state and action, plus the RM action, as median
//! and interquartile range over runs, beside the paper's numbers (task A only), with the hardware
//! and thread count the runs had, and each row's train time as a multiple of tangent's (ours and the
//! paper's: seconds on other hardware do not compare, their ratios do). Written as Markdown, LaTeX
//! (booktabs), CSV and an image.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::font::font_ready;
use crate::text::thousands;
use crate::store;
use super::vocabulary::{action_only, latex, ACTION_ORDER};
use super::reference::{paper_times, TIME_TABLE_STEPS, TIME_TABLE_TASK};
use super::stats::{median, quartiles};
use super::JobRow;
use super::vocabulary::symbol;

/// Median and quartiles of one time over runs.
#[derive(Debug, Clone, Copy)]
pub struct Spread {
    pub median: f64,
    pub q1: f64,
    pub q3: f64,
}

fn spread(values: &[f64]) -> Option<Spread> {
    let (q1, q3) = quartiles(values)?;
    Some(Spread { median: median(values)?, q1, q3 })
}

pub struct TimeRow {
    pub repr: &'static str,
    pub runs: usize,
    pub train: Option<Spread>,
    pub rollout: Option<Spread>,
    /// The paper's (train, rollout) seconds, where the task has them.
    pub paper: Option<(f64, f64)>,
}

pub struct TimeTable {
    pub task: String,
    pub rows: Vec<TimeRow>,
    /// What the runs ran on, in words (hardware, threads, budget).
    pub setting: String,
}

/// The paper's symbol with the config name, once.
fn label(repr: &str) -> String {
    let symbol = symbol(repr);
    if symbol.contains(repr) { symbol.to_string() } else { format!("{symbol} ({repr})") }
}

fn join_sorted(set: &BTreeSet<String>) -> String {
    set.iter().cloned().collect::<Vec<_>>().join(", ")
}

impl TimeTable {
    /// The table of one task, or None if it ran no representation for both state and action.
    pub fn new(task: &str, jobs: &[JobRow]) -> Option<TimeTable> {
        let all: Vec<&JobRow> = jobs.iter().filter(|j| j.task == task).collect();
        // Seconds of different CPU models do not compare: the table holds the runs of the model with
        // the most of them, and says what it left out.
        let model = |j: &JobRow| j.machine.as_ref().and_then(|m| m.cpu_model.clone());
        let mut by_model: BTreeMap<Option<String>, usize> = BTreeMap::new();
        for j in &all {
            *by_model.entry(model(j)).or_default() += 1;
        }
        let kept = by_model.iter().max_by_key(|(m, n)| (**n, std::cmp::Reverse((*m).clone()))).map(|(m, _)| m.clone());
        let in_task: Vec<&JobRow> = all.iter().copied().filter(|j| by_model.len() < 2 || Some(model(j)) == kept).collect();
        let left_out: Vec<String> = by_model
            .iter()
            .filter(|(m, _)| by_model.len() >= 2 && Some((*m).clone()) != kept)
            .map(|(m, n)| format!("{} ({n} run{})", m.as_deref().unwrap_or("CPU model not recorded"), if *n == 1 { "" } else { "s" }))
            .collect();
        let mut rows = Vec::new();
        let mut used: Vec<&JobRow> = Vec::new();
        for repr in ACTION_ORDER {
            // RM is an action only: its runs with every state representation count.
            let runs: Vec<&JobRow> =
                in_task.iter().copied().filter(|j| j.action == repr && (action_only(repr) || j.state == repr)).collect();
            if runs.is_empty() {
                continue;
            }
            let train: Vec<f64> = runs.iter().filter_map(|j| j.train_seconds).collect();
            let rollout: Vec<f64> = runs.iter().filter_map(|j| j.rollout_seconds).collect();
            rows.push(TimeRow {
                repr,
                runs: runs.len(),
                train: spread(&train),
                rollout: spread(&rollout),
                paper: if task == TIME_TABLE_TASK { paper_times(repr) } else { None },
            });
            used.extend(runs);
        }
        if rows.is_empty() {
            return None;
        }
        let mut setting = setting(task, &used);
        if !left_out.is_empty() {
            let _ = write!(setting, " Left out, as their seconds do not compare with these: the runs on {}.", left_out.join(", "));
        }
        Some(TimeTable { task: task.into(), rows, setting })
    }

    pub fn markdown(&self) -> String {
        let mut md = format!("# Time per run, task {}\n\n", self.task);
        md.push_str(
            "Wall seconds per run spent in gradient updates (train) and in env interaction (rollout): median and \
             interquartile range (q1–q3) over runs, with the same representation for state and action; RM: the \
             RM action with every state representation run.\n\n",
        );
        let _ = writeln!(md, "{}\n", self.setting);
        // Seconds on other hardware do not compare; each row's train time as a multiple of tangent's does.
        let tangent = self.rows.iter().find(|r| r.repr == "tangent");
        md.push_str("| representation | runs | train median (s) | train IQR (s) | train, paper (s) | rollout median (s) | rollout IQR (s) | rollout, paper (s) | train / tangent's | paper: train / tangent's |\n");
        md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        for row in &self.rows {
            let mut cells = self.cells(row, "–");
            let (ours, paper) = self.train_ratios(row, tangent);
            cells.push(ours.map_or("–".into(), |r| format!("{r:.2}")));
            cells.push(paper.map_or("–".into(), |r| format!("{r:.2}")));
            let _ = writeln!(md, "| {} | {} |", label(row.repr), cells.join(" | "));
        }
        md
    }

    /// A row's median train time over tangent's, and the paper's same ratio (None where either is missing).
    fn train_ratios(&self, row: &TimeRow, tangent: Option<&TimeRow>) -> (Option<f64>, Option<f64>) {
        let ours = match (row.train, tangent.and_then(|t| t.train)) {
            (Some(r), Some(t)) if t.median > 0.0 => Some(r.median / t.median),
            _ => None,
        };
        let paper = match (row.paper, tangent.and_then(|t| t.paper)) {
            (Some(r), Some(t)) if t.0 > 0.0 => Some(r.0 / t.0),
            _ => None,
        };
        (ours, paper)
    }

    /// runs, then median, IQR and paper value for train and for rollout, formatted.
    fn cells(&self, row: &TimeRow, range_dash: &str) -> Vec<String> {
        let part = |s: Option<Spread>, paper: Option<f64>| {
            let (m, iqr) = match s {
                Some(s) => (format!("{:.2}", s.median), format!("{:.2}{range_dash}{:.2}", s.q1, s.q3)),
                None => ("n/a".into(), "n/a".into()),
            };
            [m, iqr, paper.map_or("–".into(), |p| format!("{p:.1}"))]
        };
        let mut cells = vec![row.runs.to_string()];
        cells.extend(part(row.train, row.paper.map(|p| p.0)));
        cells.extend(part(row.rollout, row.paper.map(|p| p.1)));
        cells
    }

    pub fn latex(&self) -> String {
        let mut tex = String::from("% Written by `lierl report`; needs \\usepackage{booktabs} (and amssymb for \\measuredangle).\n");
        tex.push_str("\\begin{table}[!htb]\n\\centering\n\\begin{tabular}{l r r r r r r r}\n\\toprule\n");
        tex.push_str("Time (s) & Runs & \\multicolumn{3}{c}{Train} & \\multicolumn{3}{c}{Rollout} \\\\\n");
        tex.push_str("\\cmidrule(lr){3-5} \\cmidrule(lr){6-8}\n");
        tex.push_str(" & & Median & IQR & Paper & Median & IQR & Paper \\\\\n\\midrule\n");
        for row in &self.rows {
            let cells = self.cells(row, "--");
            let cells: Vec<String> = cells.into_iter().map(|c| if c == "–" { "--".into() } else { c }).collect();
            let _ = writeln!(tex, "{} & {} \\\\", latex(row.repr), cells.join(" & "));
        }
        tex.push_str("\\bottomrule\n\\end{tabular}\n");
        let setting = self.setting.replace('%', "\\%").replace('_', "\\_").replace('#', "\\#").replace('&', "\\&");
        let _ = writeln!(
            tex,
            "\\caption{{Time spent during training, task {}: median and interquartile range over runs, same \
             representation for state and action. {setting}}}\\label{{tab:times_{}}}",
            self.task, self.task
        );
        tex.push_str("\\end{table}\n");
        tex
    }

    pub fn csv(&self) -> String {
        let mut csv = String::from(
            "task,repr,runs,train_median,train_q1,train_q3,train_paper,rollout_median,rollout_q1,rollout_q3,rollout_paper,train_ratio_to_tangent,train_paper_ratio_to_tangent\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        let tangent = self.rows.iter().find(|r| r.repr == "tangent");
        for r in &self.rows {
            let (ours, paper) = self.train_ratios(r, tangent);
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                self.task,
                r.repr,
                r.runs,
                opt(r.train.map(|s| s.median)),
                opt(r.train.map(|s| s.q1)),
                opt(r.train.map(|s| s.q3)),
                opt(r.paper.map(|p| p.0)),
                opt(r.rollout.map(|s| s.median)),
                opt(r.rollout.map(|s| s.q1)),
                opt(r.rollout.map(|s| s.q3)),
                opt(r.paper.map(|p| p.1)),
                opt(ours),
                opt(paper),
            );
        }
        csv
    }

    /// Write the Markdown, LaTeX, CSV, PNG and SVG files into `dir`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        let stem = format!("time_table_{}", self.task);
        let mut written = Vec::new();
        for (ext, text) in [("md", self.markdown()), ("tex", self.latex()), ("csv", self.csv())] {
            let path = dir.join(format!("{stem}.{ext}"));
            fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
        for ext in ["png", "svg"] {
            let path = dir.join(format!("{stem}.{ext}"));
            self.draw(&path)?;
            written.push(path);
        }
        Ok(written)
    }

    /// The setting's sentences wrapped at about 150 characters, as the figure prints them under the table.
    fn footnote(&self) -> Vec<String> {
        let mut lines = vec![String::new()];
        for word in self.setting.split(' ') {
            let line = lines.last_mut().expect("one line");
            if !line.is_empty() && line.len() + word.len() > 150 {
                lines.push(word.to_string());
            } else {
                if !line.is_empty() {
                    line.push(' ');
                }
                line.push_str(word);
            }
        }
        lines
    }

    fn draw(&self, path: &Path) -> Result<()> {
        font_ready();
        // Tall enough for every footnote line (16 px each) under the rows.
        let size = (1200u32, 66 + 34 * self.rows.len() as u32 + 16 + 20 + 16 * self.footnote().len() as u32 + 12);
        match path.extension().and_then(|e| e.to_str()) {
            Some("svg") => self.render(SVGBackend::new(path, size).into_drawing_area()),
            _ => self.render(BitMapBackend::new(path, size).into_drawing_area()),
        }
        .map_err(|e| anyhow!("drawing {}: {e}", path.display()))
    }

    fn render<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<(), Box<dyn std::error::Error + '_>>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let text = |size: u32| TextStyle::from(("sans-serif", size).into_font()).color(&BLACK);
        root.draw(&Text::new(format!("Time per run (s), task {}: median, IQR (q1–q3), paper; train time ÷ tangent's", self.task), (20, 16), text(19)))?;
        // Column right edges (the first column is left-aligned at 20).
        let xs = [20, 260, 360, 480, 560, 680, 800, 880, 990, 1120];
        let headers = ["representation", "runs", "train", "train IQR", "paper", "rollout", "rollout IQR", "paper", "÷ tangent", "paper ÷ tangent"];
        let tangent = self.rows.iter().find(|r| r.repr == "tangent");
        let right = |size: u32| text(size).pos(Pos::new(HPos::Right, VPos::Center));
        let y0 = 66;
        for (i, h) in headers.iter().enumerate() {
            let style = if i == 0 { text(15).pos(Pos::new(HPos::Left, VPos::Center)) } else { right(15) };
            root.draw(&Text::new(h.to_string(), (xs[i] + if i == 0 { 0 } else { 60 }, y0), style))?;
        }
        root.draw(&PathElement::new(vec![(20, y0 - 16), (1180, y0 - 16)], BLACK.stroke_width(2)))?;
        root.draw(&PathElement::new(vec![(20, y0 + 16), (1180, y0 + 16)], BLACK.stroke_width(1)))?;
        for (r, row) in self.rows.iter().enumerate() {
            let y = y0 + 34 * (r as i32 + 1);
            if r % 2 == 1 {
                root.draw(&Rectangle::new([(20, y - 16), (1180, y + 16)], RGBColor(240, 240, 240).filled()))?;
            }
            root.draw(&Text::new(label(row.repr), (xs[0], y), text(15).pos(Pos::new(HPos::Left, VPos::Center))))?;
            let mut cells = self.cells(row, "–");
            let (ours, paper) = self.train_ratios(row, tangent);
            cells.push(ours.map_or("–".into(), |r| format!("{r:.2}")));
            cells.push(paper.map_or("–".into(), |r| format!("{r:.2}")));
            for (i, cell) in cells.into_iter().enumerate() {
                let paper = i == 3 || i == 6 || i == 8;
                let colour = if paper { RGBColor(90, 90, 90) } else { BLACK };
                root.draw(&Text::new(cell, (xs[i + 1] + 60, y), right(15).color(&colour)))?;
            }
        }
        let bottom = y0 + 34 * self.rows.len() as i32 + 16;
        root.draw(&PathElement::new(vec![(20, bottom), (1180, bottom)], BLACK.stroke_width(2)))?;
        for (k, line) in self.footnote().into_iter().enumerate() {
            root.draw(&Text::new(line, (20, bottom + 20 + 16 * k as i32), text(12)))?;
        }
        root.present()?;
        Ok(())
    }
}

/// The hardware, thread count and budget of the runs in the table, in one sentence each.
fn setting(task: &str, runs: &[&JobRow]) -> String {
    let mut processors = BTreeSet::new();
    let mut models: BTreeMap<String, usize> = BTreeMap::new();
    let mut hosts = BTreeSet::new();
    let mut cores = BTreeSet::new();
    let mut threads = BTreeSet::new();
    let mut steps = BTreeSet::new();
    let mut unrecorded = 0;
    let mut shares: Vec<f64> = Vec::new();
    for job in runs {
        match &job.machine {
            Some(m) => {
                shares.extend(m.cpu_share);
                processors.insert(m.processor.clone());
                *models.entry(m.cpu_model.clone().unwrap_or_else(|| "model not recorded".into())).or_default() += 1;
                hosts.insert(m.hostname.clone());
                if let Some(c) = m.cores {
                    cores.insert(c.to_string());
                }
            }
            None => unrecorded += 1,
        }
        if let Some(t) = job.torch_threads {
            threads.insert(format!("{t:.0}"));
        }
        if let Some(s) = job.total_steps {
            steps.insert(s as u64);
        }
    }
    let mut text = if processors.is_empty() {
        "Hardware: not recorded (no result.json).".to_string()
    } else {
        format!(
            "Hardware: {} on {} host(s) ({}){}.",
            join_sorted(&processors),
            hosts.len(),
            join_sorted(&hosts),
            if unrecorded > 0 { format!("; {unrecorded} run(s) without a record") } else { String::new() }
        )
    };
    if !models.is_empty() {
        let listed: Vec<String> = models.iter().map(|(m, n)| format!("{m} ({n} run{})", if *n == 1 { "" } else { "s" })).collect();
        let _ = write!(text, " CPU: {}.", listed.join(", "));
        // Seconds from two CPU models (or from one named and others not) do not compare.
        if models.len() > 1 {
            let _ = write!(text, " The runs come from {} CPU models (or unrecorded ones): their seconds do not compare across them.", models.len());
        }
    }
    if !cores.is_empty() {
        let _ = write!(text, " CPU cores per run: {}.", join_sorted(&cores));
    }
    let _ = write!(text, " Torch threads per run: {}.", if threads.is_empty() { "not recorded".into() } else { join_sorted(&threads) });
    // Whether the runs had their cores to themselves, as a time table's seconds need.
    if !shares.is_empty() {
        shares.sort_by(f64::total_cmp);
        let busy = shares.iter().filter(|&&s| s < store::BUSY_SHARE).count();
        let _ = write!(text, " Share of its cores each run had (CPU seconds over wall seconds × threads): {:.2}–{:.2}", shares[0], shares[shares.len() - 1]);
        if shares.len() < runs.len() {
            let _ = write!(text, " ({} of {} runs recorded it)", shares.len(), runs.len());
        }
        text.push('.');
        if busy > 0 {
            let _ = write!(text, " {busy} run(s) had under {} of their cores: other work shared them, so their seconds are longer than on an idle machine.", store::BUSY_SHARE);
        }
    }
    let steps: Vec<String> = steps.into_iter().map(thousands).collect();
    let _ = write!(text, " Env steps per run: {}", if steps.is_empty() { "not recorded".into() } else { steps.join(", ") });
    if task == TIME_TABLE_TASK {
        let _ = write!(text, " (paper: {}, its own hardware; times scale with the budget).", thousands(TIME_TABLE_STEPS));
    } else {
        text.push_str(" (the paper's time table is of task direct only).");
    }
    text
}

#[cfg(test)]
mod tests {
    use super::{setting, TimeTable};
    use crate::report::{JobRow, Machine};

    fn run(model: Option<&str>) -> JobRow {
        JobRow {
            task: "direct".into(),
            state: "tangent".into(),
            action: "tangent".into(),
            metrics: [None; 3],
            episodes: [None; 3],
            seed: None,
            train_seconds: Some(1.0),
            rollout_seconds: Some(1.0),
            total_steps: Some(200_000.0),
            torch_threads: Some(1.0),
            machine: Some(Machine { hostname: "vm".into(), processor: "x86_64".into(), cpu_model: model.map(str::to_string), cores: Some(1), cpu_share: None }),
        }
    }

    fn with_share(mut job: JobRow, share: f64) -> JobRow {
        job.machine.as_mut().unwrap().cpu_share = Some(share);
        job
    }

    /// The setting says how much of their cores the runs had, and which were slowed by other work;
    /// runs from before the record are counted, not guessed.
    #[test]
    fn the_setting_says_whether_the_runs_had_their_cores_to_themselves() {
        let idle = [with_share(run(Some("AMD EPYC")), 0.993), with_share(run(Some("AMD EPYC")), 0.998)];
        let text = setting("direct", &[&idle[0], &idle[1]]);
        assert!(text.contains("Share of its cores each run had (CPU seconds over wall seconds × threads): 0.99–1.00."), "{text}");
        assert!(!text.contains("other work"), "{text}");
        let busy = with_share(run(Some("AMD EPYC")), 0.52);
        let old = run(Some("AMD EPYC"));
        let text = setting("direct", &[&idle[0], &busy, &old]);
        assert!(text.contains(": 0.52–0.99 (2 of 3 runs recorded it). 1 run(s) had under 0.9 of their cores: other work shared them"), "{text}");
        assert!(!setting("direct", &[&old]).contains("Share of its cores"), "nothing recorded: nothing said");
    }

    /// The setting names each CPU model with its run count, and says so where the runs' seconds come
    /// from more than one (a hostname like "vm" does not tell two machines apart).
    #[test]
    fn the_table_keeps_the_runs_of_one_cpu_model_and_names_the_others() {
        let slow = |mut j: JobRow| {
            j.train_seconds = Some(9.0);
            j
        };
        let jobs = [run(Some("Intel Xeon")), run(Some("Intel Xeon")), run(Some("Intel Xeon")), slow(run(Some("AMD EPYC")))];
        let table = TimeTable::new("direct", &jobs).unwrap();
        assert_eq!((table.rows[0].runs, table.rows[0].train.unwrap().median), (3, 1.0), "the EPYC run's seconds are not pooled in");
        assert!(table.setting.contains("CPU: Intel Xeon (3 runs).") && table.setting.ends_with("Left out, as their seconds do not compare with these: the runs on AMD EPYC (1 run)."), "{}", table.setting);
        // The figure is tall enough for its footnote.
        assert!(table.footnote().iter().all(|l| l.len() <= 160) && table.footnote().len() >= 2);
        let one = TimeTable::new("direct", &jobs[..2]).unwrap();
        assert!(!one.setting.contains("Left out"), "{}", one.setting);
    }

    #[test]
    fn the_setting_names_the_cpu_models_and_refuses_to_compare_across_them() {
        let (xeon, epyc, old) = (run(Some("Intel Xeon")), run(Some("AMD EPYC")), run(None));
        let one = setting("direct", &[&xeon, &xeon]);
        assert!(one.contains("CPU: Intel Xeon (2 runs).") && !one.contains("do not compare"), "{one}");
        let mixed = setting("direct", &[&xeon, &epyc, &old]);
        assert!(mixed.contains("CPU: AMD EPYC (1 run), Intel Xeon (1 run), model not recorded (1 run)."), "{mixed}");
        assert!(mixed.contains("The runs come from 3 CPU models (or unrecorded ones): their seconds do not compare"), "{mixed}");
    }
}
