"""`lierl report`'s statistics against an independent numpy/scipy computation on the same data (issue 7).

A hand-made results set (task A, skewed success rates, cells with 12, 7 and 3 seeds) goes through the
real `lierl report` binary; its means and IQMs must equal numpy's and scipy's `trim_mean(x, 0.25)`
(rliable's IQM) to rounding, and its 95 % percentile bootstrap intervals (per cell; stratified over
cells for the marginals) must agree with numpy's within Monte-Carlo tolerance. The probability of
improvement is checked against the Mann–Whitney count, its score interval against scipy's root of
Newcombe's equation.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import trim_mean

ROOT = Path(__file__).resolve().parents[2]
EVAL_COLS = ["job_id", "task", "state_repr", "action_repr", "seed", "env_steps", "success_rate", "mean_reward",
             "mean_final_angle", "wall_seconds"]
SUMMARY_COLS = ["schema_version", "job_id", "sweep", "task", "state_repr", "action_repr", "seed", "total_steps",
                "evaluations", "final_success_rate", "final_mean_reward", "final_mean_final_angle", "train_seconds",
                "rollout_seconds", "eval_seconds", "checkpoint_seconds", "wall_seconds", "torch_threads"]
CELLS = {("tangent", "tangent"): 12, ("tangent", "quat"): 7, ("matrix", "quat"): 3, ("matrix", "tangent"): 9}
RESAMPLES = 20000


def lierl_binary() -> Path:
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    binary = target / "debug" / "lierl"
    assert binary.exists(), f"{binary} is missing: build it with `make setup` (cargo build) before the Python tests"
    return binary


def write_results(root: Path) -> dict:
    """Finished jobs with skewed final success rates; returns {(state, action): values}."""
    rng = np.random.default_rng(7)
    values = {}
    n = 0
    for (state, action), seeds in CELLS.items():
        level = {"tangent": 0.8, "quat": 0.3}[action]
        finals = np.round(np.clip(rng.beta(2, 5, seeds) * 0.5 + level - 0.2, 0, 1), 6)
        values[(state, action)] = finals
        for seed, final in enumerate(finals):
            job_id = f"{n:016x}"
            n += 1
            d = root / "direct" / state / action / f"seed-{seed}"
            d.mkdir(parents=True)
            with open(d / "eval.csv", "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(EVAL_COLS)
                for k, rate in enumerate([final / 2, final]):
                    w.writerow([job_id, "direct", state, action, seed, 6400 * (k + 1), *(repr(float(x)) for x in (rate, rate - 1, 1 - rate)), k])
            summary = dict(schema_version=1, job_id=job_id, sweep="stats", task="direct", state_repr=state,
                           action_repr=action, seed=seed, total_steps=12800, evaluations=2, final_success_rate=final,
                           final_mean_reward=final - 1, final_mean_final_angle=1 - final, train_seconds=10.0,
                           rollout_seconds=1.0, eval_seconds=0.5, checkpoint_seconds=0.0, wall_seconds=12.0,
                           torch_threads=2)
            with open(d / "summary.csv", "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(SUMMARY_COLS)
                w.writerow([repr(float(summary[c])) if isinstance(summary[c], float) else summary[c] for c in SUMMARY_COLS])
            (d / "result.json").write_text(json.dumps({**summary, "machine": {"processor": "test", "cpu_affinity": [0, 1]}}))
            (d / "job.json").write_text(json.dumps({"job_id": job_id}))
            (d / "DONE").write_text(job_id + "\n")
    (root / "sweep.json").write_text(json.dumps({"name": "stats", "grid": "handmade", "lierl_version": "test"}))
    return values


def percentile_interval(strata: list[np.ndarray], rng, resamples: int = 100_000) -> tuple[float, float]:
    """numpy's stratified percentile bootstrap of the mean of the strata's means."""
    draws = np.mean([s[rng.integers(0, len(s), (resamples, len(s)))].mean(axis=1) for s in strata], axis=0)
    return tuple(np.percentile(draws, [2.5, 97.5]))


def read_rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stats")
    values = write_results(tmp / "results" / "stats")
    done = subprocess.run(
        [str(lierl_binary()), "report", str(tmp / "results"), "--out", str(tmp / "figures"),
         "--resamples", str(RESAMPLES), "--bootstrap-seed", "3"],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return values, tmp / "figures" / "stats"


def tolerance(low: float, high: float) -> float:
    # Monte-Carlo error of a 2.5 % quantile from 20,000 resamples is ~1 % of the interval's width;
    # 5 % of the width (and an absolute floor for tiny intervals) is far outside that noise.
    return max(0.05 * (high - low), 1e-3)


def test_cell_means_iqms_and_intervals_match_numpy(report):
    values, out = report
    rows = {(r["state_repr"], r["action_repr"]): r for r in read_rows(out / "cells.csv")}
    rng = np.random.default_rng(0)
    for cell, finals in values.items():
        row = rows[cell]
        assert int(row["seeds"]) == len(finals)
        assert float(row["final_success_rate"]) == pytest.approx(finals.mean(), abs=1e-12)
        assert float(row["final_success_rate_iqm"]) == pytest.approx(trim_mean(finals, 0.25), abs=1e-12)
        low, high = percentile_interval([finals], rng)
        tol = tolerance(low, high)
        assert float(row["final_success_rate_ci_low"]) == pytest.approx(low, abs=tol), cell
        assert float(row["final_success_rate_ci_high"]) == pytest.approx(high, abs=tol), cell
        averages = (finals / 2 + finals) / 2  # the mean over the two evaluations of each job
        assert float(row["avg_success_rate"]) == pytest.approx(averages.mean(), abs=1e-12)


def test_marginals_are_stratified_bootstraps_over_cells(report):
    values, out = report
    rows = [r for r in read_rows(out / "marginals.csv") if r["metric"] == "final_success_rate"]
    rng = np.random.default_rng(1)
    checked = 0
    for row in rows:
        axis = 1 if row["axis"] == "action_repr" else 0
        strata = [v for cell, v in values.items() if cell[axis] == row["repr"]]
        assert int(row["cells"]) == len(strata) and int(row["seeds"]) == sum(map(len, strata))
        assert float(row["mean"]) == pytest.approx(np.mean([s.mean() for s in strata]), abs=1e-12)
        assert float(row["iqm"]) == pytest.approx(trim_mean(np.concatenate(strata), 0.25), abs=1e-12)
        low, high = percentile_interval(strata, rng)
        tol = tolerance(low, high)
        assert float(row["ci_low"]) == pytest.approx(low, abs=tol), row
        assert float(row["ci_high"]) == pytest.approx(high, abs=tol), row
        checked += 1
    assert checked == 4  # two action and two state marginals


def test_marginals_t_intervals_are_welch_satterthwaite(report):
    """marginals.csv's t_low/t_high: the mean of k cell means ± t(ν) · √V, with V = Σ s²ᵢ/(k² nᵢ) and
    Welch–Satterthwaite ν = V² / Σ (s²ᵢ/(k² nᵢ))²/(nᵢ − 1), clipped to [0, 1] for a success rate."""
    from scipy.stats import t as student_t

    values, out = report
    checked = 0
    for row in (r for r in read_rows(out / "marginals.csv") if r["metric"] == "final_success_rate"):
        axis = 1 if row["axis"] == "action_repr" else 0
        strata = [v for cell, v in values.items() if cell[axis] == row["repr"]]
        k = len(strata)
        parts = [s.var(ddof=1) / (k * k * len(s)) for s in strata]
        v = sum(parts)
        nu = v * v / sum(p * p / (len(s) - 1) for p, s in zip(parts, strata))
        half = student_t.ppf(0.975, nu) * np.sqrt(v)
        centre = np.mean([s.mean() for s in strata])
        assert float(row["t_low"]) == pytest.approx(max(0.0, centre - half), abs=1e-9), row
        assert float(row["t_high"]) == pytest.approx(min(1.0, centre + half), abs=1e-9), row
        checked += 1
    assert checked == 4


def test_cell_t_intervals_are_students(report):
    """cells.csv's `<metric>_t_low`/`_t_high`: a cell's mean ± t(n − 1) · s/√n (scipy's
    `t.interval`), clipped to the metric's range ([0, 1] for a success rate, [-1, 0] for the reward)."""
    from scipy.stats import t as student_t

    values, out = report
    rows = {(r["state_repr"], r["action_repr"]): r for r in read_rows(out / "cells.csv")}
    for cell, finals in values.items():
        n = len(finals)
        low, high = student_t.interval(0.95, n - 1, loc=finals.mean(), scale=finals.std(ddof=1) / np.sqrt(n))
        row = rows[cell]
        assert float(row["final_success_rate_t_low"]) == pytest.approx(max(0.0, low), abs=1e-9), cell
        assert float(row["final_success_rate_t_high"]) == pytest.approx(min(1.0, high), abs=1e-9), cell
        rewards = finals - 1
        low, high = student_t.interval(0.95, n - 1, loc=rewards.mean(), scale=rewards.std(ddof=1) / np.sqrt(n))
        assert float(row["final_mean_reward_t_low"]) == pytest.approx(max(-1.0, low), abs=1e-9), cell
        assert float(row["final_mean_reward_t_high"]) == pytest.approx(min(0.0, high), abs=1e-9), cell


def test_probability_of_improvement_is_the_mann_whitney_fraction(report):
    values, out = report
    row = next(r for r in read_rows(out / "probability_of_improvement.csv")
               if r["metric"] == "final_success_rate" and r["action_repr"] == "tangent" and r["over_action_repr"] == "quat")
    per_state = []
    for state in ("tangent", "matrix"):
        x, y = values[(state, "tangent")], values[(state, "quat")]
        per_state.append(((x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])).mean())
    assert float(row["probability"]) == pytest.approx(np.mean(per_state), abs=1e-12)
    assert int(row["states"]) == 2


def test_probability_of_improvement_interval_is_the_stratified_bootstrap_and_holm_follows(report):
    """The interval: per state, the X runs and the Y runs resampled independently, the strata's
    P(X > Y) averaged (rliable's stratified bootstrap); checked against numpy's to 5 % of its width
    (Monte-Carlo error ~1 %). The Holm-adjusted p-values: statsmodels' formula by hand."""
    values, out = report
    rows = [r for r in read_rows(out / "probability_of_improvement.csv") if r["metric"] == "final_success_rate"]
    row = next(r for r in rows if r["action_repr"] == "tangent" and r["over_action_repr"] == "quat")
    rng = np.random.default_rng(0)
    draws = []
    for _ in range(20_000):
        per_state = []
        for state in ("tangent", "matrix"):
            x, y = values[(state, "tangent")], values[(state, "quat")]
            xb, yb = rng.choice(x, len(x)), rng.choice(y, len(y))
            per_state.append(((xb[:, None] > yb[None, :]) + 0.5 * (xb[:, None] == yb[None, :])).mean())
        draws.append(np.mean(per_state))
    lo, hi = np.percentile(draws, [2.5, 97.5])
    width = max(hi - lo, 1e-9)
    assert float(row["ci_low"]) == pytest.approx(lo, abs=0.05 * width + 1e-9)
    assert float(row["ci_high"]) == pytest.approx(hi, abs=0.05 * width + 1e-9)
    # Holm over the unordered pairs of this metric: sorted p·(m − k), running maximum, capped at 1.
    pairs = {}
    for r in rows:
        pairs[tuple(sorted((r["action_repr"], r["over_action_repr"])))] = (float(r["p_value"]), float(r["p_holm"]))
    p = np.array([v[0] for v in pairs.values()])
    order = np.argsort(p, kind="stable")
    expected = np.maximum.accumulate(np.minimum(1, (len(p) - np.arange(len(p))) * p[order]))
    got = np.array([v[1] for v in pairs.values()])[order]
    np.testing.assert_allclose(got, expected, atol=1e-12)
    for r in rows:
        supported = float(r["p_holm"]) < 0.05
        assert (r["verdict"] != "no detectable difference") == supported, r


def newcombe_interval(estimate: float, sizes: list[tuple[int, int]]) -> tuple[float, float]:
    """Newcombe's (2006) method 5 for P(X > Y), averaged over strata: the θ with
    (θ̂ − θ)² = z² Σ V_s(θ) / S², V_s the Hanley–McNeil variance with m − 1 and n − 1 both N* = (m + n)/2 − 1;
    solved here with scipy's brentq."""
    from scipy.optimize import brentq
    from scipy.stats import norm
    z = norm.ppf(0.975)

    def variance(t: float) -> float:
        total = 0.0
        for m, n in sizes:
            star = (m + n) / 2 - 1
            total += t * (1 - t) / (m * n) * (1 + star * ((1 - t) / (2 - t) + t / (1 + t)))
        return total / len(sizes) ** 2

    f = lambda t: (estimate - t) ** 2 - z * z * variance(t)  # noqa: E731
    # Bracketed just inside the estimate: at θ̂ = 1 the equation also holds at θ = 1 itself.
    low = 0.0 if f(0.0) <= 0 else brentq(f, 0.0, estimate - 1e-12, xtol=1e-12)
    high = 1.0 if f(1.0) <= 0 else brentq(f, estimate + 1e-12, 1.0, xtol=1e-12)
    return low, high


def test_probability_of_improvement_score_interval_is_newcombes(report):
    """score_low, score_high: Newcombe's score interval (what the Markdown prints), against scipy's root
    of its equation; it holds the estimate, and where every X run beats every Y run it stays wide, not a
    point as the bootstrap's."""
    values, out = report
    rows = [r for r in read_rows(out / "probability_of_improvement.csv") if r["metric"] == "final_success_rate"]
    assert rows
    for row in rows:
        x_name, y_name = row["action_repr"], row["over_action_repr"]
        sizes = [(len(values[(s, x_name)]), len(values[(s, y_name)])) for s in ("tangent", "matrix")
                 if (s, x_name) in values and (s, y_name) in values]
        low, high = newcombe_interval(float(row["probability"]), sizes)
        assert float(row["score_low"]) == pytest.approx(low, abs=1e-6), row
        assert float(row["score_high"]) == pytest.approx(high, abs=1e-6), row
        assert float(row["score_low"]) <= float(row["probability"]) <= float(row["score_high"])
    # Complete separation at 3 runs against 3: the bootstrap says [1, 1]; the score interval ~[0.50, 1].
    low, high = newcombe_interval(1.0, [(3, 3)])
    assert high == 1.0 and 0.4 < low < 0.6


def test_performance_profiles_and_optimality_gaps_match_numpy(report):
    """rliable's score distribution per action (each state's cell weighs the same): the fraction of runs
    above τ, and the optimality gap mean(max(0, 1 − x)); values exact, bands the stratified bootstrap."""
    values, out = report
    rows = read_rows(out / "profiles_direct_final_success_rate.csv")
    rng = np.random.default_rng(5)
    for action in ("tangent", "quat"):
        strata = [v for (state, a), v in values.items() if a == action]
        mine = [r for r in rows if r["action_repr"] == action]
        assert len(mine) == 41 and int(mine[0]["cells"]) == len(strata) and int(mine[0]["runs"]) == sum(map(len, strata))
        for r in mine:
            tau = float(r["threshold"])
            indicators = [(s > tau).astype(float) for s in strata]
            assert float(r["fraction_above"]) == pytest.approx(np.mean([i.mean() for i in indicators]), abs=1e-12)
        for r in (mine[10], mine[20], mine[30]):  # τ = 0.25, 0.5, 0.75
            tau = float(r["threshold"])
            low, high = percentile_interval([(s > tau).astype(float) for s in strata], rng)
            tol = tolerance(low, high)
            assert float(r["ci_low"]) == pytest.approx(low, abs=tol) and float(r["ci_high"]) == pytest.approx(high, abs=tol)
    assert [float(r["threshold"]) for r in rows[:41]] == pytest.approx(np.linspace(0, 1, 41))
    summary = (out / "summary.md").read_text()
    for action in ("tangent", "quat"):
        strata = [v for (state, a), v in values.items() if a == action]
        gap = np.mean([np.maximum(0.0, 1.0 - s).mean() for s in strata])
        assert f"| {action} | {len(strata)} | {sum(map(len, strata))} | {gap:.3f} [" in summary


def test_the_seed_count_note_is_the_normal_approximation_on_the_pooled_spread(report):
    from scipy.stats import norm

    values, out = report
    ss = sum(((v - v.mean()) ** 2).sum() for v in values.values())
    df = sum(len(v) - 1 for v in values.values())
    sd = np.sqrt(ss / df)
    need = [int(np.ceil(max(2.0, 2 * (norm.ppf(0.975) + norm.ppf(0.8)) ** 2 * sd**2 / d**2))) for d in (0.05, 0.1, 0.2)]
    summary = (out / "summary.md").read_text()
    section = summary[summary.index("### final success rate"):]
    assert f"σ = {sd:.3f} (pooled over {len(values)} cells" in section
    assert f"needs about {need[0]} / {need[1]} / {need[2]} seeds" in section


def test_iqm_learning_curves_are_trimmed_means_over_seeds(report):
    values, out = report
    rows = [r for r in read_rows(out / "curves_direct.csv") if r["source"] == "sweep" and r["state_repr"] == "tangent"
            and r["action_repr"] == "tangent"]
    finals = values[("tangent", "tangent")]
    assert [float(r["env_steps"]) for r in rows] == [6400.0, 12800.0]
    for r, rates in zip(rows, (finals / 2, finals)):
        assert float(r["iqm"]) == pytest.approx(trim_mean(rates, 0.25), abs=1e-12)
        assert float(r["iqm_ci_low"]) <= float(r["iqm"]) <= float(r["iqm_ci_high"])
    assert (out / "curves_iqm_direct.png").stat().st_size > 5000


def test_the_summary_gives_each_marginal_its_welch_t_interval(report):
    """Beside the bootstrap interval, summary.md gives each marginal the Student-t interval with
    Welch–Satterthwaite degrees of freedom over its cells, clipped to [0, 1] for a success rate: scipy's t."""
    from scipy.stats import t

    values, out = report
    summary = (out / "summary.md").read_text()
    section = summary[summary.index("### final success rate"):summary.index("### average reward per step")]
    checked = 0
    for axis, label in ((1, "action, over states"), (0, "state, over actions")):
        for rep in sorted({cell[axis] for cell in values}):
            strata = [v for cell, v in values.items() if cell[axis] == rep]
            k = len(strata)
            terms = np.array([s.var(ddof=1) / len(s) / k**2 for s in strata])
            df = terms.sum() ** 2 / (terms**2 / np.array([len(s) - 1 for s in strata])).sum()
            estimate = np.mean([s.mean() for s in strata])
            half = t.ppf(0.975, df) * np.sqrt(terms.sum())
            low, high = max(0.0, estimate - half), min(1.0, estimate + half)
            row = next(line for line in section.splitlines() if line.startswith(f"| {label} | {rep} |"))
            assert row.rstrip().endswith(f"| [{low:.3f}, {high:.3f}] |"), (row, low, high)
            checked += 1
    assert checked == 4


def test_the_committed_comparisons_difference_intervals_are_welchs_t_intervals():
    """figures/compare_study_direct_vs_precision_direct: each cell's B − A interval is Welch's two-sample
    t interval (scipy's t, Welch–Satterthwaite ν) of the seeds both sweeps ran, and the pooled row's
    that of the mean over cells of the differences."""
    from scipy.stats import t as student_t

    def jobs(sweep):
        with open(ROOT / "figures" / sweep / "jobs.csv") as f:
            return list(csv.DictReader(f))

    a, b = jobs("study_direct"), jobs("precision_direct")
    with open(ROOT / "figures/compare_study_direct_vs_precision_direct/compare_study_direct_vs_precision_direct.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows, "the committed comparison is empty"

    def welch(parts):  # parts: [(weight, values)]
        v = [w * w * np.var(x, ddof=1) / len(x) for w, x in parts]
        total = sum(v)
        df = total ** 2 / sum(vi ** 2 / (len(x) - 1) for vi, (_, x) in zip(v, parts))
        return student_t.ppf(0.975, df) * np.sqrt(total)

    pooled_parts = {}
    for row in rows:
        metric = row["metric"]
        if row["state_repr"] == "all":
            continue
        cell = (row["state_repr"], row["action_repr"])
        seeds_b = {r["seed"] for r in b if (r["state_repr"], r["action_repr"]) == cell}
        xa = np.array([float(r[metric]) for r in a if (r["state_repr"], r["action_repr"]) == cell and r["seed"] in seeds_b])
        xb = np.array([float(r[metric]) for r in b if (r["state_repr"], r["action_repr"]) == cell])
        assert (len(xa), len(xb)) == (int(row["seeds_a"]), int(row["seeds_b"])), "matched by seed"
        difference = xb.mean() - xa.mean()
        half = welch([(-1.0, xa), (1.0, xb)])
        assert float(row["difference"]) == pytest.approx(difference, abs=1e-12)
        assert float(row["difference_ci_low"]) == pytest.approx(difference - half, abs=1e-9), (cell, metric)
        assert float(row["difference_ci_high"]) == pytest.approx(difference + half, abs=1e-9), (cell, metric)
        pooled_parts.setdefault(metric, []).append((xa, xb))
    for row in rows:
        if row["state_repr"] != "all":
            continue
        strata = pooled_parts[row["metric"]]
        k = len(strata)
        difference = np.mean([xb.mean() - xa.mean() for xa, xb in strata])
        half = welch([p for xa, xb in strata for p in ((-1.0 / k, xa), (1.0 / k, xb))])
        assert float(row["difference_ci_low"]) == pytest.approx(difference - half, abs=1e-9), row["metric"]
        assert float(row["difference_ci_high"]) == pytest.approx(difference + half, abs=1e-9), row["metric"]


def _exact_two_sided(per_stratum: list[dict], observed) -> float:
    """P(|Σ statistic| ≥ |observed|) for independent strata, each a {value: probability} of
    exact Fractions, convolved by brute force."""
    from fractions import Fraction
    total = {Fraction(0): Fraction(1)}
    for dist in per_stratum:
        nxt: dict = {}
        for a, pa in total.items():
            for b, pb in dist.items():
                nxt[a + b] = nxt.get(a + b, 0) + pa * pb
        total = nxt
    return float(sum(p for v, p in total.items() if abs(v) >= abs(observed)))


def _relabellings(x, y, statistic) -> dict:
    """Every way to label |x| of the pooled runs X, each equally likely: {statistic: probability}."""
    from fractions import Fraction
    from itertools import combinations
    pooled = list(x) + list(y)
    splits = list(combinations(range(len(pooled)), len(x)))
    dist: dict = {}
    for chosen in splits:
        xs = [pooled[i] for i in chosen]
        ys = [pooled[i] for i in range(len(pooled)) if i not in chosen]
        v = statistic(xs, ys)
        dist[v] = dist.get(v, 0) + Fraction(1, len(splits))
    return dist


def _as_count(v: str):
    """A metric as the fraction of episodes (or steps) it is."""
    from fractions import Fraction
    return Fraction(float(v)).limit_denominator(10 ** 8)


def test_the_committed_improvement_p_values_are_exact_permutation_p_values():
    """figures/study_direct/probability_of_improvement.csv: every p-value is the exact two-sided
    permutation p of "P(X > Y) averaged over the states is ½" (every relabelling of the runs within
    each state, enumerated here with itertools and Fractions), not a Monte-Carlo one with its floor
    1/2001, and the Holm values and verdicts follow from them."""
    from fractions import Fraction

    with open(ROOT / "figures/study_direct/jobs.csv") as f:
        jobs = list(csv.DictReader(f))
    with open(ROOT / "figures/study_direct/probability_of_improvement.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows, "the committed table is empty"

    def poi(xs, ys):
        wins = sum(Fraction(1) if a > b else Fraction(1, 2) if a == b else Fraction(0) for a in xs for b in ys)
        return wins / (len(xs) * len(ys)) - Fraction(1, 2)

    checked = 0
    below_floor = 0
    for row in rows:
        if row["action_repr"] > row["over_action_repr"]:
            continue  # each unordered pair once (the table holds both orders with one p)
        metric, x, y = row["metric"], row["action_repr"], row["over_action_repr"]
        strata, observed = [], Fraction(0)
        states = sorted({j["state_repr"] for j in jobs})
        for s in states:
            xs = [_as_count(j[metric]) for j in jobs if (j["state_repr"], j["action_repr"]) == (s, x)]
            ys = [_as_count(j[metric]) for j in jobs if (j["state_repr"], j["action_repr"]) == (s, y)]
            if xs and ys:
                strata.append(_relabellings(xs, ys, poi))
                observed += poi(xs, ys)
        assert len(strata) == int(row["states"])
        # P(X > Y) with ties as ties: equal counts of successful episodes count half, whatever the
        # float sums of their rates (tangent and r6 in the matrix state both won 1,248 of 5,280).
        assert float(row["probability"]) == pytest.approx(float(observed / len(strata) + Fraction(1, 2)), abs=1e-12), (metric, x, y)
        p = _exact_two_sided(strata, observed)
        assert float(row["p_value"]) == pytest.approx(p, rel=1e-9, abs=1e-15), (metric, x, y)
        below_floor += p < 1 / 2001
        checked += 1
    assert checked == 3 * 21
    assert below_floor > 0, "the exact p-values reach below the old Monte-Carlo floor"


def test_the_committed_comparisons_pooled_p_values_are_exact():
    """figures/compare_study_direct_vs_study_direct_td3: the pooled row's p (Holm over the 3 metrics)
    is the exact permutation p of the mean over cells of (mean B − mean A), the metrics as counts."""
    from fractions import Fraction

    def jobs(sweep):
        with open(ROOT / "figures" / sweep / "jobs.csv") as f:
            return list(csv.DictReader(f))

    a, b = jobs("study_direct"), jobs("study_direct_td3")
    with open(ROOT / "figures/compare_study_direct_vs_study_direct_td3/compare_study_direct_vs_study_direct_td3.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["state_repr"] == "all"]
    assert len(rows) == 3

    def difference(xa, xb):
        return sum(xb, Fraction(0)) / len(xb) - sum(xa, Fraction(0)) / len(xa)

    raw = []
    for row in rows:
        metric = row["metric"]
        cells = sorted({(r["state_repr"], r["action_repr"]) for r in b})
        strata, observed = [], Fraction(0)
        for cell in cells:
            seeds_b = {r["seed"] for r in b if (r["state_repr"], r["action_repr"]) == cell}
            xa = [_as_count(r[metric]) for r in a if (r["state_repr"], r["action_repr"]) == cell and r["seed"] in seeds_b]
            xb = [_as_count(r[metric]) for r in b if (r["state_repr"], r["action_repr"]) == cell]
            # Labelled A: the statistic of a relabelling is mean(B side) − mean(A side).
            strata.append(_relabellings(xa, xb, lambda sa, sb: difference(sa, sb)))
            observed += difference(xa, xb)
        raw.append(_exact_two_sided(strata, observed))
    order = np.argsort(raw, kind="stable")
    holm = np.maximum.accumulate(np.minimum(1, (3 - np.arange(3)) * np.array(raw)[order]))
    expected = np.empty(3)
    expected[order] = holm
    for row, p in zip(rows, expected):
        assert float(row["p_value_holm"]) == pytest.approx(p, rel=1e-9, abs=1e-15), row["metric"]


def test_no_committed_interval_has_zero_width_and_the_ceiling_gets_clopper_pearson():
    """figures/*/cells.csv and marginals.csv: no 95 % t interval of width 0 from 2 seeds or more;
    where a cell's seeds all scored alike, its success rates carry scipy's Clopper–Pearson interval of
    the pooled evaluation episodes (`_t_source` = episodes), its reward none."""
    from scipy.stats import binomtest

    episodes_of = {}
    for job_file in (ROOT / "experiments/results").glob("*/*/*/*/seed-*/job.json"):
        job = json.loads(job_file.read_text())
        episodes_of[job["job_id"]] = job["eval"]["episodes"]
    checked = 0
    for cells_csv in sorted((ROOT / "figures").glob("*/cells.csv")):
        jobs_csv = cells_csv.parent / "jobs.csv"
        if not jobs_csv.exists():
            continue
        jobs = list(csv.DictReader(open(jobs_csv)))
        rows = list(csv.DictReader(open(cells_csv)))
        assert not rows or "avg_success_rate_t_source" in rows[0], f"{cells_csv} was written by an older lierl: `make figures`"
        for row in rows:
            for metric in ("avg_success_rate", "final_success_rate", "final_mean_reward"):
                low, high = row[f"{metric}_t_low"], row[f"{metric}_t_high"]
                if int(row["seeds"]) >= 2 and low and high:
                    assert float(high) > float(low), (cells_csv, row["state_repr"], row["action_repr"], metric)
                if row.get(f"{metric}_t_source") != "episodes":
                    continue
                runs = [j for j in jobs if (j["task"], j["state_repr"], j["action_repr"]) == (row["task"], row["state_repr"], row["action_repr"])]
                if any(j["job_id"] not in episodes_of for j in runs):
                    continue  # a sweep whose job files are not committed
                trials = [episodes_of[j["job_id"]] * (int(j["evaluations"]) if metric == "avg_success_rate" else 1) for j in runs]
                successes = sum(round(float(j[metric]) * n) for j, n in zip(runs, trials))
                ci = binomtest(successes, sum(trials)).proportion_ci(confidence_level=0.95, method="exact")
                assert float(low) == pytest.approx(ci.low, abs=1e-9) and float(high) == pytest.approx(ci.high, abs=1e-9), (cells_csv, row)
                checked += 1
    for marginals_csv in sorted((ROOT / "figures").glob("*/marginals.csv")):
        for row in csv.DictReader(open(marginals_csv)):
            if int(row["seeds"]) > int(row["cells"]) and row["t_low"] and row["t_high"]:
                assert float(row["t_high"]) > float(row["t_low"]), (marginals_csv, row)
    assert checked > 0, "the committed sweeps have cells at the ceiling"
    # Nor in any table of the committed reports.
    import re
    for md in sorted((ROOT / "figures").glob("*/*.md")):
        for line in md.read_text().splitlines():
            if line.startswith("|"):
                for lo, hi in re.findall(r"\[([+-]?\d+\.\d+), ([+-]?\d+\.\d+)\]", line):
                    assert lo != hi, (md, line)


def test_the_committed_decomposition_is_the_least_squares_two_way_fit():
    """figures/study_direct/decomposition.csv: the action and state effects and the interaction are
    those of numpy's least-squares fit of the 6 × 6 cell means (RM left out) on action and state
    dummies, each part's standard deviation on its degrees of freedom."""
    cells = [r for r in csv.DictReader(open(ROOT / "figures/study_direct/cells.csv")) if r["action_repr"] != "rm"]
    rows = {(r["metric"], r["part"]): r for r in csv.DictReader(open(ROOT / "figures/study_direct/decomposition.csv"))}
    states = sorted({r["state_repr"] for r in cells})
    actions = sorted({r["action_repr"] for r in cells})
    assert len(cells) == len(states) * len(actions) == 36
    for metric in ("avg_success_rate", "final_success_rate", "final_mean_reward"):
        y = np.array([float(r[metric]) for r in cells])
        design = np.column_stack([np.ones(len(cells))]
                                 + [[r["action_repr"] == a for r in cells] for a in actions[1:]]
                                 + [[r["state_repr"] == s for r in cells] for s in states[1:]]).astype(float)
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        fitted = design @ coef
        residual = y - fitted
        # The fitted effects, centred: each action's fitted mean over states minus the grand mean.
        by_action = np.array([fitted[[r["action_repr"] == a for r in cells]].mean() for a in actions]) - fitted.mean()
        by_state = np.array([fitted[[r["state_repr"] == s for r in cells]].mean() for s in states]) - fitted.mean()
        expected = {
            "action": np.sqrt((by_action ** 2).sum() / (len(actions) - 1)),
            "state": np.sqrt((by_state ** 2).sum() / (len(states) - 1)),
            "interaction": np.sqrt((residual ** 2).sum() / ((len(actions) - 1) * (len(states) - 1))),
        }
        for part, value in expected.items():
            row = rows[(metric, part)]
            assert float(row["sd"]) == pytest.approx(value, abs=1e-12), (metric, part)
            assert 0 <= float(row["ci_low"]) <= float(row["ci_high"]), row


def test_the_committed_seed_paired_p_values_are_exact_sign_flip_p_values():
    """figures/study_direct/probability_of_improvement.csv's paired columns: for every action pair the
    runs of one seed in one state are a pair; the p-value is the exact sign-flip p of the mean over states
    of the mean paired difference (every flip pattern, convolved as Fractions here), Holm over the pairs."""
    from fractions import Fraction

    jobs = list(csv.DictReader(open(ROOT / "figures/study_direct/jobs.csv")))
    rows = [r for r in csv.DictReader(open(ROOT / "figures/study_direct/probability_of_improvement.csv"))
            if r["metric"] == "final_success_rate" and r["action_repr"] < r["over_action_repr"]]
    value = {(j["state_repr"], j["action_repr"], j["seed"]): _as_count(j["final_success_rate"]) for j in jobs}
    states = sorted({j["state_repr"] for j in jobs})
    raw = []
    for row in rows:
        x, y = row["action_repr"], row["over_action_repr"]
        strata, observed, blocks = [], Fraction(0), 0
        for s in states:
            seeds = sorted({k[2] for k in value if k[:2] == (s, x)} & {k[2] for k in value if k[:2] == (s, y)})
            if not seeds:
                continue
            blocks += len(seeds)
            for seed in seeds:
                d = (value[(s, x, seed)] - value[(s, y, seed)]) / len(seeds)
                strata.append({d: Fraction(1, 2), -d: Fraction(1, 2)} if d else {Fraction(0): Fraction(1)})
                observed += d
        assert int(row["paired_blocks"]) == blocks
        raw.append((row, _exact_two_sided(strata, observed)))
    for row, p in raw:
        assert float(row["paired_p_value"]) == pytest.approx(p, rel=1e-9, abs=1e-15), (row["action_repr"], row["over_action_repr"])
    p = np.array([v for _, v in raw])
    order = np.argsort(p, kind="stable")
    holm = np.empty(len(p))
    holm[order] = np.maximum.accumulate(np.minimum(1, (len(p) - np.arange(len(p))) * p[order]))
    for (row, _), h in zip(raw, holm):
        assert float(row["paired_p_holm"]) == pytest.approx(h, rel=1e-9, abs=1e-15)
