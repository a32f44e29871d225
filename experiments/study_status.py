"""REPRODUCTION.md's generated part for the paper-scale study: its status line and the paper's findings.

`make figures` runs it after `lierl report` on the committed results (the same copy the figures come
from), so what REPRODUCTION.md says between the markers always says what is committed:
- the status line "**Status: N of M jobs done** (…)": M and which jobs are done come from `lierl plan
  GRID --results COPY --json` (the grid owns the job count, lierl's store what "finished" means);
- the marginal means per action and per state representation with their 95 % t intervals, from
  `figures/<sweep>/marginals.csv`, the metrics named as `summary.md` titles them;
- the findings table, copied from `figures/<sweep>/claims_direct.md`, and the opening page's verdict table
  (its finding and verdict columns);
- the time tables of `study_direct_time` and `study_direct_time_avx2` (the runs made for them on an
  idle machine, one per kind of CPU), from their `time_table_direct.md`;
- the rel_scale grid against the study (`study_direct_rel_scale`'s runs against the study's,
  pooled over the states), and the findings read with its tangent runs in place of the study's, from
  `lierl report --compare study_direct study_direct_rel_scale`;
- the TD3 cross-check against the study (`study_direct_td3` against the same cells with DDPG), pooled and
  by cell, beside the follow-up paper's TD3 numbers (`src/report/reference/primer_td3_final_success.csv`),
  from `lierl report --compare study_direct study_direct_td3`.
`lierl report` owns every number and verdict; this script only places them.
tests/reproduction.rs checks both against the committed jobs and figures.

Usage: python3 experiments/study_status.py LIERL RESULTS FIGURES_DIR REPRODUCTION.md
(LIERL the lierl binary, RESULTS the committed copy of experiments/results: the script runs
`LIERL plan experiments/<sweep>.toml --results RESULTS/<sweep> --json` for each of PLANNED's grids)
"""

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

# The time tables' runs, one grid per kind of CPU (experiments/<sweep>.toml): the first is the time table,
# the others stand beside it once they have runs.
TIME_SWEEPS = ["study_direct_time", "study_direct_time_avx2"]


def markers(name: str) -> tuple[str, str]:
    """Where a generated block of REPRODUCTION.md begins and ends."""
    return (f"<!-- {name}: written by `make figures` (experiments/study_status.py); do not edit by hand -->",
            f"<!-- end of the {name} -->")
SEEDS_FOR_CLAIMS = 3  # issue 19: the claims are answered once every cell has this many seeds


def claims_table(claims: Path) -> str:
    """The findings table of a claims file: its Markdown table lines, unchanged."""
    lines = [line for line in claims.read_text().splitlines() if line.startswith("|")]
    if not lines:
        raise SystemExit(f"{claims} has no findings table: run `lierl report` first")
    return "\n".join(lines)


def marginals_table(figures: Path) -> str:
    """Task A's marginal means, one row per axis and representation, one column per metric."""
    titles = dict(
        (m.group(2), m.group(1))
        for m in re.finditer(r"^### (.+) \(`(\w+)`\)$", (figures / "summary.md").read_text(), re.MULTILINE)
    )
    rows = [r for r in csv.DictReader((figures / "marginals.csv").open()) if r["task"] == "direct"]
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    keys = list(dict.fromkeys((r["axis"], r["repr"]) for r in rows))
    by = {(r["axis"], r["repr"], r["metric"]): r for r in rows}

    def value(r: dict | None) -> str:
        if r is None:
            return "–"
        t = f" [{float(r['t_low']):.3f}, {float(r['t_high']):.3f}]" if r["t_low"] else ""
        return f"{float(r['mean']):.3f}{t}"

    axis_word = {"action_repr": "action, over states", "state_repr": "state, over actions"}
    lines = [
        "| marginal | representation | " + " | ".join(titles.get(m, m) for m in metrics) + " |",
        "|---|---|" + "---:|" * len(metrics),
    ]
    for axis, repr_ in keys:
        cells = " | ".join(value(by.get((axis, repr_, m))) for m in metrics)
        lines.append(f"| {axis_word.get(axis, axis)} | {repr_} | {cells} |")
    return "\n".join(lines)


def decomposition_table(figures: Path) -> str:
    """Task A's two-way decomposition of the cell means, from lierl's decomposition.csv: one row per
    part, one column per metric."""
    path = figures / "decomposition.csv"
    rows = [r for r in csv.DictReader(path.open()) if r["task"] == "direct"] if path.is_file() else []
    if not rows:
        return ""
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    by = {(r["part"], r["metric"]): r for r in rows}
    words = {"action": "action effects", "state": "state effects", "interaction": "interaction (with the seed noise)"}
    lines = ["| part (SD) | " + " | ".join(metrics) + " |", "|---|" + "---:|" * len(metrics)]
    for part in dict.fromkeys(r["part"] for r in rows):
        cells = " | ".join(f"{float(r['sd']):.3f} [{float(r['ci_low']):.3f}, {float(r['ci_high']):.3f}]"
                           for r in (by[(part, m)] for m in metrics))
        lines.append(f"| {words.get(part, part)} | {cells} |")
    return "\n".join(lines)


def wall_spread(jobs_csv: Path) -> str:
    """"; 571–1919 s per job on one thread (Intel(R) Xeon(R) Processor, 114 jobs), 3045–3318 s (AMD EPYC,
    2 jobs)": the wall seconds per CPU model, from lierl's jobs.csv (its `cpu_model` column: seconds from
    CPUs of different kinds do not compare)."""
    if not jobs_csv.is_file():
        return ""
    by_cpu: dict[str, list[float]] = {}
    for row in csv.DictReader(jobs_csv.open()):
        by_cpu.setdefault(row.get("cpu_model") or "CPU model not recorded", []).append(float(row["wall_seconds"]))
    parts = [f"{min(w):.0f}–{max(w):.0f} s" + (" per job on one thread" if k == 0 else "") + f" ({cpu}, {len(w)} jobs)"
             for k, (cpu, w) in enumerate(sorted(by_cpu.items(), key=lambda item: min(item[1])))]
    return "; " + ", ".join(parts) if parts else ""


def status(plan: dict, figures: Path) -> str:
    sweep = plan["sweep"]
    jobs = plan["jobs"]
    done = [j for j in jobs if j["state"] == "done"]
    rows = [next(csv.DictReader((Path(j["dir"]) / "summary.csv").open())) for j in done]
    cell_of = lambda job: (job["task"], job["state_repr"], job["action_repr"])  # noqa: E731
    cells = {cell_of(j["job"]) for j in jobs}
    seeds = {cell: 0 for cell in cells}
    for r in rows:
        seeds[cell_of(r)] += 1
    most = max(sum(1 for j in jobs if cell_of(j["job"]) == c) for c in cells)
    counts = " / ".join(str(sum(1 for n in seeds.values() if n == k)) for k in range(most, 0, -1))
    spread = wall_spread(figures / sweep / "jobs.csv")
    fewest = min(seeds.values())
    text = (
        f"**Status: {len(done)} of {len(jobs)} jobs done** (cells with {' / '.join(map(str, range(most, 0, -1)))} "
        f"seeds: {counts}, {sum(1 for n in seeds.values() if n == 0)} cells not started; every run's numbers in "
        f"[`figures/{sweep}/jobs.csv`](figures/{sweep}/jobs.csv), per cell in `cells.csv` and the heatmaps{spread})."
    )
    claims = figures / sweep / "claims_direct.md"
    if not claims.is_file():
        return text + "\n"
    if fewest >= SEEDS_FOR_CLAIMS:
        lead = (
            f"Every cell has at least {fewest} seeds: the paper's findings, answered from these runs by "
            f"[`figures/{sweep}/claims_direct.md`](figures/{sweep}/claims_direct.md) (the tests it runs, "
            "Holm-corrected, are written there):"
        )
    else:
        lead = (
            f"**Provisional** — the fewest seeds in a cell is {fewest}, and the claims are answered once every "
            f"cell has {SEEDS_FOR_CLAIMS} ({SEEDS_FOR_CLAIMS * len(cells)} runs); what the committed runs say "
            f"today, by [`figures/{sweep}/claims_direct.md`](figures/{sweep}/claims_direct.md) (the tests it "
            "runs, Holm-corrected, are written there):"
        )
    means = (
        "Marginal means (each cell weighs the same; RM's cells in the state marginals too) with their 95 % t "
        f"intervals (Welch; [`summary.md`](figures/{sweep}/summary.md) has the bootstrap intervals, the "
        "probabilities of improvement and the optimality gaps):"
    )
    decomposition = decomposition_table(figures / sweep)
    if decomposition:
        decomposition = (
            "\n\nThe two-way decomposition of the 6 × 6 cell means (RM's cells left out): the standard deviation of "
            "the action effects, the state effects and what neither explains, with 95 % basic bootstrap intervals "
            f"over the seeds in each cell ([`decomposition.csv`](figures/{sweep}/decomposition.csv)):\n\n" + decomposition
        )
    return f"{text}\n\n{lead}\n\n{claims_table(claims)}\n\n{means}\n\n{marginals_table(figures / sweep)}{decomposition}\n"


def time_table(figures: Path) -> str:
    """The time tables of the runs made for them on an idle machine: each one's setting line and table
    (the first's "not run yet" where it has none; a later one only once it has runs)."""
    blocks = []
    for k, sweep in enumerate(TIME_SWEEPS):
        md = figures / sweep / "time_table_direct.md"
        if not md.is_file():
            if k == 0:
                blocks.append(f"Not run yet: `lierl run experiments/{sweep}.toml --cores-per-worker 1` on an otherwise "
                              f"idle machine, then `make figures`.\n")
            continue
        lines = md.read_text().splitlines()
        setting = next((line for line in lines if line.startswith("Hardware:")), "")
        table = "\n".join(line for line in lines if line.startswith("|"))
        again = "the study's 6 diagonal pairs and quat→rm × 3 seeds again" if k == 0 else "the same 21 jobs on another kind of CPU"
        blocks.append(f"[`figures/{sweep}/time_table_direct.md`](figures/{sweep}/time_table_direct.md) (also as LaTeX "
                      f"and an image): {again}, run with nothing else on the machine. {setting}\n\n{table}\n")
    return "\n".join(blocks)


# The study in the authors' rel_scale mode (SPEC §2) against the study's rel: A, B of --compare.
BOX_BOUND = ("study_direct", "study_direct_rel_scale")
# The TD3 cross-check against the study's DDPG runs of the same cells: A, B of --compare.
TD3 = ("study_direct", "study_direct_td3")
# The grids whose plans `make figures` writes for this script (the grid owns its job count).
PLANNED = ["study_direct", BOX_BOUND[1], TD3[1]]
REPO = Path(__file__).resolve().parent.parent
PRIMER = REPO / "src/report/reference/primer_td3_final_success.csv"


def pooled_rows(compare: Path) -> tuple[str, list[str]]:
    """A comparison's task-A pooled verdict and its table lines (header and rule included)."""
    lines = compare.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("## Task direct, pooled"))
    table = []
    for line in lines[head + 2:]:
        if not line.startswith("|"):
            break
        table.append(line)
    return lines[head].split(": ", 1)[1], table


def box_bound(figures: Path, plan: dict) -> str:
    """The box-bound grid's pooled comparison with the study and the findings with its runs in place."""
    a, b = BOX_BOUND
    if plan["sweep"] != b:
        raise SystemExit(f"the box-bound plan is sweep {plan['sweep']!r}, not {b!r}")
    folder = figures / f"compare_{a}_vs_{b}"
    compare = folder / f"compare_{a}_vs_{b}.md"
    # Until every action has run in rel_scale, B's runs sit beside the study's rel ones: a mixed comparison,
    # read from the findings with B's actions in place of the study's. Once every action has, B's own
    # findings are the comparison in one mode (on the cells it has run so far).
    actions = {j["job"]["action_repr"] for j in plan["jobs"] if j["state"] == "done"}
    every_action = len(actions) == 7
    claims = figures / b / "claims_direct.md" if every_action else folder / f"claims_direct_with_{b}.md"
    if not compare.is_file() or not claims.is_file():
        return f"Not run yet: `lierl run experiments/{b}.toml`, then `make figures`.\n"
    verdict, pooled = pooled_rows(compare)
    mixed = "" if every_action else (
        f" — a mixed comparison while only {', '.join(sorted(actions))} actions have run in `rel_scale` "
        "(the others are the study's, in `rel`)")
    if every_action:
        cell = lambda j: (j["job"]["state_repr"], j["job"]["action_repr"])  # noqa: E731
        run = {cell(j) for j in plan["jobs"] if j["state"] == "done"}
        findings = (f"The paper's findings on B's own runs, every action in `rel_scale` ({len(run)} of its "
                    f"{len({cell(j) for j in plan['jobs']})} cells "
                    f"run so far; a finding whose cells have not all run reads \"not testable yet\") "
                    f"([`{claims.relative_to(figures.parent)}`]({claims.relative_to(figures.parent)})):\n\n")
    else:
        note = next(line for line in claims.read_text().splitlines() if line.startswith("Written by `lierl report --compare"))
        left = note.split(" Left out, ", 1)[1].rstrip(".") if " Left out, " in note else ""
        findings = (f"The paper's findings with B's runs in place of the study's{mixed} "
                    f"([`{claims.relative_to(figures.parent)}`]({claims.relative_to(figures.parent)}){'; left out: ' + left.split(': ', 1)[1] if left else ''}):\n\n")
    return (
        f"**{plan['done']} of {len(plan['jobs'])} `rel_scale` runs done** ([`{compare.relative_to(figures.parent)}`]({compare.relative_to(figures.parent)})). "
        f"The authors' `rel_scale` mode (B = `{b}`: tangent at 0.1π per component, the other actions scaled "
        f"towards the limit) against the study's `rel` mode (A = `{a}`), pooled over the "
        f"cells both ran{mixed}: {verdict}.\n\n" + "\n".join(pooled) + "\n\n"
        + findings + claims_table(claims) + "\n"
    )


def td3(figures: Path, plan: dict) -> str:
    """The TD3 cross-check: pooled against DDPG, then final success by cell beside the Primer's TD3."""
    a, b = TD3
    if plan["sweep"] != b:
        raise SystemExit(f"the TD3 plan is sweep {plan['sweep']!r}, not {b!r}")
    stem = f"compare_{a}_vs_{b}"
    compare, table = figures / stem / f"{stem}.md", figures / stem / f"{stem}.csv"
    if not compare.is_file():
        return f"Not run yet: `lierl run experiments/{b}.toml`, then `make figures`.\n"
    verdict, pooled = pooled_rows(compare)
    primer = {r["action_repr"]: r for r in csv.DictReader(PRIMER.open())}
    cells = [r for r in csv.DictReader(table.open())
             if r["metric"] == "final_success_rate" and r["state_repr"] != "all" and r["task"] == "direct"]
    cells.sort(key=lambda r: -float(r["mean_b"]))

    def paper(action: str) -> str:
        r = primer.get(action)
        if r is None:
            return "–"
        return f"{float(r['final_success_rate']):.3f}" if r["final_success_rate"] else r["note"]

    rows = ["| cell (state → action) | seeds | DDPG (the study) | TD3 | TD3 − DDPG [95 % CI] | Primer, TD3 on its pick-and-place |",
            "|---|---:|---:|---:|---:|---:|"]
    for r in cells:
        ci = f" [{float(r['difference_ci_low']):+.3f}, {float(r['difference_ci_high']):+.3f}]" if r["difference_ci_low"] else ""
        rows.append(f"| {r['state_repr']} → {r['action_repr']} | {r['seeds_b']} | {float(r['mean_a']):.3f} | "
                    f"{float(r['mean_b']):.3f} | {float(r['difference']):+.3f}{ci} | {paper(r['action_repr'])} |")
    link = compare.relative_to(figures.parent)
    return (
        f"**{plan['done']} of {len(plan['jobs'])} TD3 runs done** ([`{link}`]({link})). TD3 (B = `{b}`) against "
        f"DDPG (A = `{a}`) in the cells both ran, pooled: {verdict}.\n\n" + "\n".join(pooled) + "\n\n"
        "Final success rate by cell, TD3's order, beside the follow-up paper's TD3 on another task "
        f"([`{PRIMER.relative_to(REPO)}`]({PRIMER.relative_to(REPO)}); an ordering to compare, not numbers):\n\n"
        + "\n".join(rows) + "\n"
    )


def verdicts(figures: Path, plan: dict) -> str:
    """The opening page's table: each finding with its verdict under both families, from the study's
    claims file (its Markdown table's first, third and fourth columns), and how many runs it rests on."""
    claims = figures / plan["sweep"] / "claims_direct.md"
    if not claims.is_file():
        return "No verdicts yet: the study has no claims file.\n"
    rows = [line.split(" | ") for line in claims_table(claims).splitlines()[2:]]
    done = sum(1 for j in plan["jobs"] if j["state"] == "done")
    lines = [f"The paper's findings on task A, from the {done} runs of `{plan['sweep']}` committed so far "
             f"([`figures/{plan['sweep']}/claims_direct.md`](figures/{plan['sweep']}/claims_direct.md) has the evidence):",
             "", "| finding | verdict | Holm over all pairs instead |", "|---|---|---|"]
    for cells in rows:
        lines.append(f"| {cells[0].removeprefix('| ')} | {cells[2]} | {cells[3]} |")
    return "\n".join(lines) + "\n"


def replace_block(text: str, name: str, content: str, where: Path) -> str:
    begin, end = markers(name)
    if begin not in text or end not in text:
        raise SystemExit(f"{where} lacks the markers {begin!r} … {end!r} that say where the {name} goes")
    a, b = text.index(begin) + len(begin), text.index(end)
    return text[:a] + "\n" + content + text[b:]


def plans(lierl: Path, results: Path) -> dict[str, dict]:
    """Each planned grid's `lierl plan --json` against the committed results."""
    out = {}
    for name in PLANNED:
        done = subprocess.run([str(lierl), "plan", str(REPO / "experiments" / f"{name}.toml"), "--results",
                               str(results / name), "--json"], capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"lierl plan of {name} failed: {done.stderr.strip()}")
        out[name] = json.loads(done.stdout)
    return out


def main(lierl: Path, results: Path, figures: Path, reproduction: Path) -> str:
    plan = plans(lierl, results)
    text = status(plan["study_direct"], figures)
    s = replace_block(reproduction.read_text(), "study status", text, reproduction)
    s = replace_block(s, "verdicts", verdicts(figures, plan["study_direct"]), reproduction)
    s = replace_block(s, "time table", time_table(figures), reproduction)
    s = replace_block(s, "box-bound comparison", box_bound(figures, plan[BOX_BOUND[1]]), reproduction)
    s = replace_block(s, "TD3 comparison", td3(figures, plan[TD3[1]]), reproduction)
    reproduction.write_text(s)
    return text


if __name__ == "__main__":
    if len(sys.argv) != 5:
        raise SystemExit(__doc__)
    print(main(*map(Path, sys.argv[1:])))
