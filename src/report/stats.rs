//! The report's statistics, written out so every number can be traced: means, quantiles, the
//! interquartile mean, 95 % intervals and the probability of improvement (as in Agarwal et al.,
//! "Deep RL at the edge of the statistical precipice", and their `rliable` library).
//!
//! Intervals are seeded stratified percentile bootstraps (rliable's): deterministic — the bootstrap
//! draws from a SplitMix64 generator seeded by the caller, so a report run twice on the same results
//! writes the same intervals. At the 2–5 seeds a cell has here, a percentile bootstrap of a mean spans
//! about the seeds' range and covers less than it says (~75 % for one cell of 3 seeds, ~85 % for a
//! marginal over 6 such cells; measured in the tests), so beside each marginal the summary prints the
//! Student-t interval with Welch–Satterthwaite degrees of freedom ([`welch_interval`]), exact under
//! normal seeds at any count; and the spreads of marginal means (the claims) draw each cell's mean
//! with its residuals rescaled to the unbiased variance ([`resampled_mean`]).
//!
//! What the statistics claim from few seeds is kept honest two ways. A stratum (cell) of one run has
//! no spread to resample, so the bootstrap would take it for certain: intervals are only given where
//! every stratum holds two runs or more ([`resamplable`]; else None, and the report says why). And
//! "X beats Y" is tested by permuting the runs' labels within each stratum, which is exact under "the
//! label does not matter" at any seed count — with one seed per cell across six states it cannot go
//! below 1/32, so one seed per cell can never carry a corrected claim. Its p-value counts every
//! relabelling (`super::exact`); only strata past that module's bound sample them ([`permutation_p`]). And the
//! probability of improvement's interval that the reports print is Newcombe's score interval
//! ([`improvement_score_interval`]), not the bootstrap's, which collapses to a point where the runs
//! of a few seeds separate.
//!
//! What it costs at the paper's scale (100 seeds a cell, a billion resampled draws): each result is
//! computed once (`remembered`: a memo keyed by every input), independent ones on every core
//! ([`parallel_map`]), and P(X > Y) of a resample or a permutation from ranks taken once
//! (`RankedPair`) — the same numbers to the last bit as the sorting loops they replace (tested).
//!
//! Reference tests: beside this module's unit tests, python_workers/tests/test_report_statistics.py
//! recomputes the report's numbers independently (numpy and scipy: means, IQMs, bootstrap and t intervals, Welch, Newcombe, Holm, profiles) from the real `lierl report`'s output and
//! from the committed figures.

/// SplitMix64 (Steele, Lea, Flood 2014): tiny, fast, and good enough for resampling indices.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform index in `0..n` (multiply-shift; the bias is below 2⁻³² for any n a report sees).
    /// One [`SplitMix64::next_u64`] a call, whatever n.
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 32) * n as u64) >> 32) as usize
    }

    /// The state `k` calls of [`SplitMix64::next_u64`] (or of `below`) would leave, in one step: the
    /// state only ever adds its increment, so a draw nothing uses need not be made.
    pub fn skip(&mut self, k: u64) {
        self.0 = self.0.wrapping_add(k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    }
}

/// The interval of Σ wᵢ·mean(xᵢ) — a mean of cell means (wᵢ = 1/k), a difference of means (±1/k) —
/// as Student-t with Welch–Satterthwaite degrees of freedom: V = Σ wᵢ² sᵢ²/nᵢ, ν = V² / Σ (wᵢ² sᵢ²/nᵢ)²/(nᵢ−1),
/// estimate ± t(ν) √V. Exact for one part under normal seeds at any count (3 seeds in one cell:
/// ±4.30 s/√3), where a percentile bootstrap of 3 seeds spans about their range and covers ~75 %
/// (measured in the tests); for several parts of unequal variances it is Welch's approximation, which
/// covers somewhat less than nominal where one small, noisy part dominates V (six normal cells, one
/// of them a noisy 2-seed cell: ~90 %).
/// None where a part has fewer than two values; the estimate itself where every part is constant.
pub fn welch_interval(estimate: f64, parts: &[(f64, &[f64])], confidence: f64) -> Option<(f64, f64)> {
    if parts.is_empty() || parts.iter().any(|(_, x)| x.len() < 2) {
        return None;
    }
    let terms: Vec<(f64, f64)> = parts
        .iter()
        .map(|(w, x)| {
            let n = x.len() as f64;
            let m = x.iter().sum::<f64>() / n;
            let variance = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
            (w * w * variance / n, n - 1.0)
        })
        .collect();
    let total: f64 = terms.iter().map(|(v, _)| v).sum();
    if total <= 0.0 {
        return Some((estimate, estimate));
    }
    let df = total * total / terms.iter().map(|(v, dof)| v * v / dof).sum::<f64>();
    let half = t_quantile(1.0 - (1.0 - confidence) / 2.0, df) * total.sqrt();
    Some((estimate - half, estimate + half))
}

/// The p-quantile (p in (½, 1)) of Student's t distribution with `df` > 0 degrees of freedom, by
/// bisection on its CDF, 1 − ½ I_{ν/(ν+t²)}(ν/2, ½) (regularised incomplete beta).
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let upper_tail = |t: f64| 0.5 * incomplete_beta(df / 2.0, 0.5, df / (df + t * t));
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while upper_tail(hi) > 1.0 - p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if upper_tail(mid) > 1.0 - p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// ln Γ(x), x > 0 (Lanczos, g = 7, 9 terms: ~15 digits).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9, 676.520_368_121_885_1, -1_259.139_216_722_402_8, 771.323_428_777_653_1,
        -176.615_029_162_140_6, 12.507_343_278_686_905, -0.138_571_095_265_720_12, 9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let sum = C[1..].iter().enumerate().fold(C[0], |acc, (i, c)| acc + c / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The regularised incomplete beta function I_x(a, b) by its continued fraction (modified Lentz).
fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - incomplete_beta(b, a, 1.0 - x);
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp() / a;
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = if d.abs() < tiny { 1.0 / tiny } else { 1.0 / d };
    let mut f = d;
    for m in 1..500 {
        let m = m as f64;
        for numerator in [m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)), -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0))] {
            d = 1.0 + numerator * d;
            d = if d.abs() < tiny { 1.0 / tiny } else { 1.0 / d };
            c = 1.0 + numerator / c;
            if c.abs() < tiny {
                c = tiny;
            }
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    front * f
}

/// The x with I_x(a, b) = p, by bisection (I is increasing in x).
fn inverse_incomplete_beta(p: f64, a: f64, b: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if incomplete_beta(a, b, mid) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// The Clopper–Pearson ("exact") interval of a proportion, k successes in n trials (n ≥ 1): the beta
/// quantiles Beta(α/2; k, n − k + 1) and Beta(1 − α/2; k + 1, n − k), 0 and 1 at the ends — scipy's
/// `binomtest(k, n).proportion_ci(method="exact")`. It covers at least its level for any p.
pub fn clopper_pearson(k: u64, n: u64, confidence: f64) -> (f64, f64) {
    let tail = (1.0 - confidence) / 2.0;
    let (k, n) = (k.min(n) as f64, n as f64);
    let low = if k == 0.0 { 0.0 } else { inverse_incomplete_beta(tail, k, n - k + 1.0) };
    let high = if k == n { 1.0 } else { inverse_incomplete_beta(1.0 - tail, k + 1.0, n - k) };
    (low, high)
}

/// One bootstrap draw of the mean of `values` (n ≥ 2): the mean of n values drawn with replacement,
/// its deviation from the sample mean scaled by √(n/(n−1)) — resampling the residuals rescaled to the
/// unbiased variance. The plain draw's variance is (n−1)/n · s²/n, too small by a third at 3 seeds a
/// cell and by half at 2, so its intervals cover less than they say; the rescaled one's is s²/n, the
/// textbook standard error of a mean. The bootstrap intervals of statistics of cell means that are
/// not linear (the spreads of marginal means, `claims`) draw their cell means here; linear ones have
/// [`welch_interval`]. (A stratum of one run draws its one value: it gets no interval anyway.)
pub fn resampled_mean(values: &[f64], rng: &mut SplitMix64) -> f64 {
    let n = values.len();
    let drawn = (0..n).map(|_| values[rng.below(n)]).sum::<f64>() / n as f64;
    if n < 2 {
        return drawn;
    }
    let centre = values.iter().sum::<f64>() / n as f64;
    centre + (drawn - centre) * (n as f64 / (n as f64 - 1.0)).sqrt()
}

/// A stable 64-bit hash (FNV-1a) of a label, to give every cell its own bootstrap stream: a cell's
/// interval then does not depend on which other cells the report happens to see.
pub fn stream_seed(seed: u64, label: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in label.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// The indices of `values` in ascending order (`total_cmp`, stable).
fn ascending(values: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    order
}

/// The q-quantile of already sorted values, interpolated linearly between order statistics
/// (numpy's default, "type 7").
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    quantile_sorted(&sorted(values), q)
}

pub fn median(values: &[f64]) -> Option<f64> {
    quantile(values, 0.5)
}

/// The first and third quartiles.
pub fn quartiles(values: &[f64]) -> Option<(f64, f64)> {
    let s = sorted(values);
    Some((quantile_sorted(&s, 0.25)?, quantile_sorted(&s, 0.75)?))
}

fn iqm_sorted(sorted: &[f64]) -> Option<f64> {
    // scipy.stats.trim_mean(x, 0.25), as rliable computes it: drop ⌊n/4⌋ values at each end.
    let cut = sorted.len() / 4;
    mean(&sorted[cut..sorted.len() - cut])
}

/// The interquartile mean: the mean of the middle half of the values (robust to a few outlying
/// seeds, less noisy than the median).
pub fn iqm(values: &[f64]) -> Option<f64> {
    iqm_sorted(&sorted(values))
}

/// Everything a bootstrap result is a function of: which computation, the bootstrap's settings, the
/// stream's label and every value (its bits, each group after its length).
#[derive(Debug, Hash, PartialEq, Eq)]
struct MemoKey {
    what: u8,
    seed: u64,
    resamples: usize,
    confidence: u64,
    label: String,
    data: Vec<u64>,
}

type Memo<T> = std::sync::LazyLock<std::sync::Mutex<std::collections::HashMap<MemoKey, T>>>;

// A report asks for the same interval several times (a cell's in its table, its heatmap, the summary
// and the claims); each is a pure function of its key, so it is computed once (in any thread).
static INTERVALS: Memo<Option<(f64, f64)>> = std::sync::LazyLock::new(Default::default);
static IMPROVEMENTS: Memo<Option<Improvement>> = std::sync::LazyLock::new(Default::default);

/// The most results a memo keeps before it starts over (a report needs tens of thousands).
const MEMO_LIMIT: usize = 1 << 20;

fn remembered<T: Clone>(memo: &Memo<T>, key: MemoKey, compute: impl FnOnce() -> T) -> T {
    if let Some(found) = memo.lock().expect("the memo's lock").get(&key).cloned() {
        return found;
    }
    let value = compute(); // outside the lock: two threads may compute one key, to the same value
    let mut m = memo.lock().expect("the memo's lock");
    if m.len() >= MEMO_LIMIT {
        m.clear();
    }
    m.insert(key, value.clone());
    value
}

/// `f` of every item, in the items' order, computed on as many threads as this process may use
/// (its CPU mask): the report's independent bootstraps (each seeded by its own label, so the same
/// numbers on any thread count).
pub fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    // Items dealt round-robin: neighbours (one action's thresholds, one task's pairs) cost alike.
    let f = &f;
    let mut parts: Vec<Vec<(usize, R)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| scope.spawn(move || items.iter().enumerate().skip(t).step_by(threads).map(|(i, item)| (i, f(item))).collect::<Vec<_>>()))
            .collect();
        handles.into_iter().map(|h| h.join().expect("a report thread panicked")).collect()
    });
    let mut out: Vec<(usize, R)> = parts.drain(..).flatten().collect();
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

impl Bootstrap {
    fn memo_key<'a>(&self, what: u8, label: &str, groups: impl Iterator<Item = &'a [f64]>) -> MemoKey {
        let mut data = Vec::new();
        for group in groups {
            data.push(group.len() as u64);
            data.extend(group.iter().map(|v| v.to_bits()));
        }
        MemoKey { what, seed: self.seed, resamples: self.resamples, confidence: self.confidence.to_bits(), label: label.into(), data }
    }
}

/// What a bootstrap interval is computed for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Statistic {
    /// The mean of the strata's means: every stratum (cell) weighs the same, however many seeds
    /// it has finished so far.
    MeanOfMeans,
    /// The interquartile mean of all values pooled over the strata.
    PooledIqm,
}

impl Statistic {
    pub fn of(self, strata: &[&[f64]]) -> Option<f64> {
        let strata: Vec<&[f64]> = strata.iter().copied().filter(|s| !s.is_empty()).collect();
        if strata.is_empty() {
            return None;
        }
        match self {
            Statistic::MeanOfMeans => mean(&strata.iter().map(|s| mean(s).expect("non-empty")).collect::<Vec<_>>()),
            Statistic::PooledIqm => iqm(&strata.concat()),
        }
    }
}

/// How the bootstrap runs: the number of resamples, the confidence level and the seed.
#[derive(Debug, Clone, Copy)]
pub struct Bootstrap {
    pub resamples: usize,
    pub confidence: f64,
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Bootstrap {
        Bootstrap { resamples: 2000, confidence: 0.95, seed: 0 }
    }
}

/// A p-value as the reports print it: three decimals down to 0.001, then two significant digits
/// ("5.4e-8"), for an exact p. A p from `sampled` random permutations says so with its standard
/// error, and where the test statistic's own p (`raw`) is at the floor 1/(B + 1) it is a bound, "<"
/// (Holm-adjusted, "≤"): no value below the floor is known.
pub fn p_text(p: f64, sampled: Option<usize>, raw: f64) -> String {
    let value = |p: f64| if p >= 0.001 || p == 0.0 { format!("{p:.3}") } else { format!("{p:.1e}") };
    match sampled {
        None => value(p),
        Some(b) => {
            let floor = 1.0 / (b as f64 + 1.0);
            if raw <= floor * (1.0 + 1e-9) {
                let sign = if p > raw * (1.0 + 1e-9) { "≤" } else { "<" };
                format!("{sign} {} ({b} sampled permutations, none as extreme)", value(p.max(floor)))
            } else {
                format!("{} ± {} ({b} sampled permutations)", value(p), value((raw * (1.0 - raw) / b as f64).sqrt() * p / raw))
            }
        }
    }
}

/// "[lo, hi]" with `digits` decimals, or why there is none ("[no interval: a cell of one run]").
/// An interval of width 0 (every stratum's runs alike) is no interval and says so; a narrow one
/// gets the decimals (up to four more) that tell its ends apart.
pub fn interval_text(ci: Option<(f64, f64)>, digits: usize) -> String {
    match ci {
        Some((lo, hi)) if hi <= lo => "[no interval: no spread across the seeds]".into(),
        Some((lo, hi)) => {
            let digits = (digits..=digits + 4).find(|&d| format!("{lo:.d$}") != format!("{hi:.d$}")).unwrap_or(digits + 4);
            format!("[{lo:.digits$}, {hi:.digits$}]")
        }
        None => "[no interval: a cell of one run]".into(),
    }
}

/// Whether the stratified bootstrap can speak for these strata: every non-empty stratum holds at
/// least two values. With a stratum of one run it would read that run as certain.
pub fn resamplable(strata: &[&[f64]]) -> bool {
    strata.iter().any(|s| !s.is_empty()) && strata.iter().all(|s| s.is_empty() || s.len() >= 2)
}

impl Bootstrap {
    /// [`Bootstrap::interval`] where the strata allow one ([`resamplable`]), else None: the interval a
    /// report prints beside a mean over seeds.
    pub fn seed_interval(&self, strata: &[&[f64]], statistic: Statistic, label: &str) -> Option<(f64, f64)> {
        if !resamplable(strata) {
            return None;
        }
        self.interval(strata, statistic, label)
    }

    /// The percentile interval of `statistic` under the stratified bootstrap: each resample draws,
    /// within every stratum independently, as many values as it holds, with replacement. A single
    /// stratum is the ordinary bootstrap over seeds. `label` names the stream (see `stream_seed`).
    /// At 2–5 seeds a cell it covers less than its nominal level (see the module's header); the
    /// summary prints [`welch_interval`] beside it.
    pub fn interval(&self, strata: &[&[f64]], statistic: Statistic, label: &str) -> Option<(f64, f64)> {
        let key = self.memo_key(statistic as u8, label, strata.iter().copied());
        remembered(&INTERVALS, key, || self.computed_interval(strata, statistic, label))
    }

    fn computed_interval(&self, strata: &[&[f64]], statistic: Statistic, label: &str) -> Option<(f64, f64)> {
        let strata: Vec<&[f64]> = strata.iter().copied().filter(|s| !s.is_empty()).collect();
        statistic.of(&strata)?;
        let mut rng = SplitMix64::new(stream_seed(self.seed, label));
        let mut draws = Vec::with_capacity(self.resamples.max(1));
        match statistic {
            Statistic::MeanOfMeans => {
                let mut buffers: Vec<Vec<f64>> = strata.iter().map(|s| vec![0.0; s.len()]).collect();
                let mut means = Vec::with_capacity(strata.len());
                for _ in 0..self.resamples.max(1) {
                    for (stratum, buffer) in strata.iter().zip(buffers.iter_mut()) {
                        for slot in buffer.iter_mut() {
                            *slot = stratum[rng.below(stratum.len())];
                        }
                    }
                    means.clear();
                    means.extend(buffers.iter().map(|b| mean(b).expect("non-empty")));
                    draws.push(mean(&means).expect("non-empty"));
                }
            }
            Statistic::PooledIqm => {
                // The resample's sorted values, without sorting: each draw counts at its value's place
                // in the pooled values sorted once; equal values under `total_cmp` are the same bits, so
                // this is the sorted concatenation `iqm` would make (same draws, same order of draws).
                let pooled: Vec<f64> = strata.concat();
                let order = ascending(&pooled);
                let mut place = vec![0usize; pooled.len()];
                for (k, &i) in order.iter().enumerate() {
                    place[i] = k;
                }
                let offsets: Vec<usize> = strata.iter().scan(0, |start, s| { let o = *start; *start += s.len(); Some(o) }).collect();
                let mut counts = vec![0usize; pooled.len()];
                let mut resample = Vec::with_capacity(pooled.len());
                for _ in 0..self.resamples.max(1) {
                    counts.iter_mut().for_each(|c| *c = 0);
                    for (stratum, &offset) in strata.iter().zip(&offsets) {
                        for _ in 0..stratum.len() {
                            counts[place[offset + rng.below(stratum.len())]] += 1;
                        }
                    }
                    resample.clear();
                    for (k, &c) in counts.iter().enumerate() {
                        resample.extend(std::iter::repeat_n(pooled[order[k]], c));
                    }
                    draws.push(iqm_sorted(&resample).expect("non-empty"));
                }
            }
        }
        draws.sort_by(f64::total_cmp);
        let tail = (1.0 - self.confidence) / 2.0;
        Some((quantile_sorted(&draws, tail)?, quantile_sorted(&draws, 1.0 - tail)?))
    }
}

impl Bootstrap {
    /// The pointwise percentile bands of a performance profile — at each threshold τ (ascending), the
    /// mean over strata of the fraction of a stratum's values above τ — under the stratified
    /// bootstrap, every threshold read off the same resamples (rliable's way: a resample is a set of
    /// runs, and its whole profile is one draw). None unless [`resamplable`]. Each value is classed
    /// once by how many thresholds it exceeds, so a resample costs O(runs + thresholds).
    pub fn profile_bands(&self, strata: &[&[f64]], thresholds: &[f64], label: &str) -> Option<Vec<(f64, f64)>> {
        assert!(thresholds.windows(2).all(|w| w[0] <= w[1]), "thresholds ascend");
        let strata: Vec<&[f64]> = strata.iter().copied().filter(|s| !s.is_empty()).collect();
        if !resamplable(&strata) || thresholds.is_empty() {
            return None;
        }
        let levels: Vec<Vec<usize>> =
            strata.iter().map(|s| s.iter().map(|&v| thresholds.partition_point(|&tau| v > tau)).collect()).collect();
        let mut rng = SplitMix64::new(stream_seed(self.seed, label));
        let resamples = self.resamples.max(1);
        let mut draws: Vec<Vec<f64>> = vec![Vec::with_capacity(resamples); thresholds.len()];
        let mut histogram = vec![0usize; thresholds.len() + 1];
        let mut totals = vec![0.0; thresholds.len()];
        for _ in 0..resamples {
            totals.iter_mut().for_each(|t| *t = 0.0);
            for level in &levels {
                histogram.iter_mut().for_each(|h| *h = 0);
                for _ in 0..level.len() {
                    histogram[level[rng.below(level.len())]] += 1;
                }
                // Above threshold t: the drawn values exceeding more than t thresholds.
                let mut above = 0usize;
                for t in (0..thresholds.len()).rev() {
                    above += histogram[t + 1];
                    totals[t] += above as f64 / level.len() as f64;
                }
            }
            for (t, total) in totals.iter().enumerate() {
                draws[t].push(total / levels.len() as f64);
            }
        }
        let tail = (1.0 - self.confidence) / 2.0;
        draws
            .iter_mut()
            .map(|d| {
                d.sort_by(f64::total_cmp);
                Some((quantile_sorted(d, tail)?, quantile_sorted(d, 1.0 - tail)?))
            })
            .collect()
    }
}

/// P(X > Y) for one value drawn from each set, ties counting half (the Mann–Whitney U statistic
/// over |x|·|y|). Rank-based: O((|x| + |y|) log |y|), so it scales to 100 seeds per cell and to
/// thousands of bootstrap resamples.
pub fn prob_greater(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let y = sorted(y);
    let mut wins = 0.0;
    for a in x {
        let below = y.partition_point(|b| b < a);
        let not_above = y.partition_point(|b| b <= a);
        wins += below as f64 + 0.5 * (not_above - below) as f64;
    }
    Some(wins / (x.len() * y.len()) as f64)
}

/// The probability of improvement with its stratified-bootstrap interval and its permutation
/// p-value for "no difference": the interval resamples, within every stratum, the X runs and the Y
/// runs independently with replacement and averages the strata's P(X > Y) (rliable's formulation);
/// it is None unless every stratum has two runs a side ([`resamplable`]). The p-value permutes the X
/// and Y labels within each stratum ([`permutation_p`], statistic |P − ½|), so it is valid at any
/// seed count and never smaller than the permutations allow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Improvement {
    pub probability: f64,
    pub strata: usize,
    /// The stratified-bootstrap interval (rliable's).
    pub ci: Option<(f64, f64)>,
    /// The score interval ([`improvement_score_interval`]): the one the reports print, as the
    /// bootstrap's collapses where the runs separate (3 runs beating 3: [1.00, 1.00]).
    pub score: Option<(f64, f64)>,
    /// Two-sided permutation p-value of P = ½: exact ([`super::exact::improvement_p`]) unless
    /// `sampled` says how many random permutations it came from instead.
    pub p_value: f64,
    /// None for an exact p; Some(B) where the strata were past the exact bound and B permutations
    /// were drawn (p = (1 + extreme)/(1 + B), never below 1/(1 + B)).
    pub sampled: Option<usize>,
}

impl Bootstrap {
    pub fn improvement(&self, pairs: &[(&[f64], &[f64])], label: &str) -> Option<Improvement> {
        let key = self.memo_key(u8::MAX, label, pairs.iter().flat_map(|&(x, y)| [x, y]));
        remembered(&IMPROVEMENTS, key, || self.computed_improvement(pairs, label))
    }

    /// [`Bootstrap::improvement`] computed on its general path, every P(X > Y) of a permutation or
    /// a resample by sorting (the path runs holding a NaN take), and not remembered: the same numbers
    /// to the last bit as the ranked path, several times slower — the baseline `make bench` times
    /// the ranked path against (`examples/bench_statistics.rs`).
    pub fn improvement_by_sorting(&self, pairs: &[(&[f64], &[f64])], label: &str) -> Option<Improvement> {
        self.computed_improvement_on(pairs, label, false, true)
    }

    fn computed_improvement(&self, pairs: &[(&[f64], &[f64])], label: &str) -> Option<Improvement> {
        self.computed_improvement_on(pairs, label, true, true)
    }

    /// `rank`: P(X > Y) of the permutations and resamples from ranks taken once (else by sorting);
    /// `exact`: the p-value exact where the strata allow (else always from sampled permutations, the
    /// path strata past the exact bound take, which the tests reach this way).
    fn computed_improvement_on(&self, pairs: &[(&[f64], &[f64])], label: &str, rank: bool, exact: bool) -> Option<Improvement> {
        let pairs: Vec<(&[f64], &[f64])> = pairs.iter().copied().filter(|(x, y)| !x.is_empty() && !y.is_empty()).collect();
        let (probability, strata) = probability_of_improvement(&pairs)?;
        let statistic = |split: &[(Vec<f64>, Vec<f64>)]| {
            let total: f64 = split.iter().map(|(x, y)| prob_greater(x, y).expect("non-empty")).sum();
            (total / split.len() as f64 - 0.5).abs()
        };
        // Ranked once, each permutation and resample below costs O(|x| + |y|) a stratum; NaN has no
        // rank, so runs holding one take the general path (the same numbers, slower).
        let ranked: Option<Vec<RankedPair>> = (rank && pairs.iter().all(|(x, y)| x.iter().chain(y.iter()).all(|v| !v.is_nan())))
            .then(|| pairs.iter().map(|&(x, y)| RankedPair::new(x, y)).collect());
        let exact = if exact { super::exact::improvement_p(&pairs) } else { None };
        let sampled = exact.is_none().then_some(self.resamples.max(1));
        let p_value = match (&ranked, exact) {
            (_, Some(p)) => p,
            (Some(ranked), None) if !enumerated(&pairs) => {
                let observed: Vec<(Vec<f64>, Vec<f64>)> = pairs.iter().map(|(a, b)| (a.to_vec(), b.to_vec())).collect();
                let threshold = statistic(&observed) * (1.0 - 1e-12) - 1e-15; // as permutation_p
                let mut rng = SplitMix64::new(stream_seed(self.seed, &format!("{label}/permutation")));
                let permutations = self.resamples.max(1);
                let mut extreme = 0usize;
                let mut shuffled: Vec<Vec<u64>> = ranked.iter().map(|r| Vec::with_capacity(r.mid2.len())).collect();
                for _ in 0..permutations {
                    let mut total = 0.0;
                    for (r, ranks) in ranked.iter().zip(shuffled.iter_mut()) {
                        // Fisher–Yates from the end, as `permutation_p` shuffles, over the ranks: the
                        // last |y| places are final once the swap reaches the first of them, so the X
                        // side's rank sum is the total less theirs, and the |x| − 1 draws still due
                        // move nothing this sum sees — the stream skips them (the same next stratum).
                        ranks.clear();
                        ranks.extend_from_slice(&r.mid2);
                        let nx = r.x.len();
                        let mut y_sum = 0u64;
                        for i in (nx..ranks.len()).rev() {
                            ranks.swap(i, rng.below(i + 1));
                            y_sum += ranks[i];
                        }
                        rng.skip(nx as u64 - 1);
                        total += r.with_x_rank_sum(r.mid2_total - y_sum);
                    }
                    if (total / ranked.len() as f64 - 0.5).abs() >= threshold {
                        extreme += 1;
                    }
                }
                (1 + extreme) as f64 / (1 + permutations) as f64
            }
            _ => permutation_p(&pairs, &statistic, self, label),
        };
        // The score interval's variance is the Mann–Whitney estimate's, defined for any run counts (a
        // stratum of one run a side is a coin with variance θ(1 − θ)); the bootstrap's is not: it would
        // read a single run as certain.
        let sizes: Vec<(usize, usize)> = pairs.iter().map(|(x, y)| (x.len(), y.len())).collect();
        let score = improvement_score_interval(probability, &sizes, self.confidence);
        if !pairs.iter().all(|(x, y)| x.len() >= 2 && y.len() >= 2) {
            return Some(Improvement { probability, strata, ci: None, score, p_value, sampled });
        }
        let mut rng = SplitMix64::new(stream_seed(self.seed, label));
        let resamples = self.resamples.max(1);
        let mut draws = Vec::with_capacity(resamples);
        match &ranked {
            Some(ranked) => {
                let mut counts: Vec<(Vec<u64>, Vec<u64>)> = ranked.iter().map(|r| (vec![0; r.x.len()], vec![0; r.y.len() + 1])).collect();
                for _ in 0..resamples {
                    let mut total = 0.0;
                    for (r, (cx, cy)) in ranked.iter().zip(counts.iter_mut()) {
                        cx.iter_mut().for_each(|c| *c = 0);
                        cy.iter_mut().for_each(|c| *c = 0);
                        for _ in 0..r.x.len() {
                            cx[r.x_place[rng.below(r.x.len())]] += 1;
                        }
                        for _ in 0..r.y.len() {
                            cy[r.y_place[rng.below(r.y.len())]] += 1;
                        }
                        total += r.resampled(cx, cy);
                    }
                    draws.push(total / ranked.len() as f64);
                }
            }
            None => {
                let (mut xb, mut yb) = (Vec::new(), Vec::new());
                for _ in 0..resamples {
                    let mut total = 0.0;
                    for (x, y) in &pairs {
                        xb.clear();
                        yb.clear();
                        xb.extend((0..x.len()).map(|_| x[rng.below(x.len())]));
                        yb.extend((0..y.len()).map(|_| y[rng.below(y.len())]));
                        total += prob_greater(&xb, &yb).expect("non-empty");
                    }
                    draws.push(total / pairs.len() as f64);
                }
            }
        }
        draws.sort_by(f64::total_cmp);
        let tail = (1.0 - self.confidence) / 2.0;
        let ci = Some((quantile_sorted(&draws, tail)?, quantile_sorted(&draws, 1.0 - tail)?));
        Some(Improvement { probability, strata, ci, score, p_value, sampled })
    }
}

/// One stratum of an X-against-Y comparison without NaN, ranked once, so that P(X > Y) of a
/// resample or of a permutation of its labels is a count, not a sort. Every count is a whole number
/// of half-wins, exact in f64, so each gives [`prob_greater`]'s value to the last bit (tested).
struct RankedPair<'a> {
    x: &'a [f64],
    y: &'a [f64],
    /// Each x's and each y's place in its own side sorted ascending (`total_cmp`, stable).
    x_place: Vec<usize>,
    y_place: Vec<usize>,
    /// For the x at each place: how many y are below it and how many not above it (ties by `==`).
    below: Vec<usize>,
    not_above: Vec<usize>,
    /// Twice the midrank (1-based, ties by `==`) of each pooled value, x's first, then y's, and their sum.
    mid2: Vec<u64>,
    mid2_total: u64,
}

/// The place of each value in `order` (the inverse permutation).
fn places(order: &[usize]) -> Vec<usize> {
    let mut place = vec![0; order.len()];
    for (k, &i) in order.iter().enumerate() {
        place[i] = k;
    }
    place
}

impl<'a> RankedPair<'a> {
    fn new(x: &'a [f64], y: &'a [f64]) -> RankedPair<'a> {
        let pooled: Vec<f64> = x.iter().chain(y.iter()).copied().collect();
        let mid2: Vec<u64> = super::exact::midranks2(&pooled).into_iter().map(|r| r as u64).collect();
        let (x_order, y_order) = (ascending(x), ascending(y));
        let (mut below, mut not_above) = (Vec::with_capacity(x.len()), Vec::with_capacity(x.len()));
        let (mut lo, mut hi) = (0usize, 0usize);
        for &i in &x_order {
            let a = x[i];
            while lo < y_order.len() && y[y_order[lo]] < a {
                lo += 1;
            }
            while hi < y_order.len() && y[y_order[hi]] <= a {
                hi += 1;
            }
            below.push(lo);
            not_above.push(hi);
        }
        let mid2_total = mid2.iter().sum();
        RankedPair { x, y, x_place: places(&x_order), y_place: places(&y_order), below, not_above, mid2, mid2_total }
    }

    /// P(X > Y) where the pooled values labelled X (|x| of them) have `rank_sum` as the sum of
    /// their `mid2`: Mann–Whitney's U = (rank sum of X) − |X|(|X| + 1)/2.
    fn with_x_rank_sum(&self, rank_sum: u64) -> f64 {
        let (nx, ny) = (self.x.len() as u64, self.y.len() as u64);
        let u2 = rank_sum - nx * (nx + 1);
        (u2 as f64 / 2.0) / (nx * ny) as f64
    }

    /// P(X > Y) of the resample holding the x at place p `cx[p]` times and the y at place q `cy[q]`
    /// times (`cy` has one slot more, a scratch slot for its running sums).
    fn resampled(&self, cx: &[u64], cy: &mut [u64]) -> f64 {
        // cy becomes its running sums: cy[k] = how many drawn y sit below place k.
        let mut run = 0u64;
        for c in cy.iter_mut() {
            let here = *c;
            *c = run;
            run += here;
        }
        let wins2: u64 = cx.iter().zip(self.below.iter().zip(&self.not_above)).map(|(&c, (&lo, &hi))| c * (cy[lo] + cy[hi])).sum();
        (wins2 as f64 / 2.0) / (self.x.len() * self.y.len()) as f64
    }
}

/// Whether [`permutation_p`] enumerates these strata's splits exactly (one stratum, ≤ 100,000 splits).
fn enumerated(strata: &[(&[f64], &[f64])]) -> bool {
    matches!(strata, [(a, b)] if combinations(a.len() + b.len(), a.len()).is_some_and(|c| c <= MAX_ENUMERATED))
}

/// The standard normal quantile, by bisection of erfc (exact to ~1e-12; only called a few times).
pub fn normal_quantile(p: f64) -> f64 {
    let upper_tail = |z: f64| 0.5 * erfc(z / std::f64::consts::SQRT_2);
    let (mut lo, mut hi) = (-40.0_f64, 40.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if 1.0 - upper_tail(mid) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// erfc by Chebyshev fitting (Numerical Recipes' erfcc): fractional error below 1.2e-7 everywhere,
/// so a 95 % quantile to six decimals.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.26551223
        + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (-0.18628806 + t * (0.27886807
        + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// The score interval of a probability of improvement θ = P(X > Y), averaged over strata of `sizes`
/// (m X runs, n Y runs each): Newcombe's method 5 ("Confidence intervals for an effect size measure
/// based on the Mann–Whitney statistic. Part 2", Statistics in Medicine 2006) — the Hanley–McNeil
/// variance of the Mann–Whitney estimate with both m − 1 and n − 1 replaced by N* = (m + n)/2 − 1,
///   V(θ) = θ(1 − θ)/(mn) · [1 + N*((1 − θ)/(2 − θ) + θ/(1 + θ))],
/// taken at the θ tested, not at the estimate (as Wilson's interval for a proportion), and for
/// strata the variance of their average, Σ V_s(θ)/S². The interval is every θ with
/// (θ̂ − θ)² ≤ z² V(θ). Unlike the percentile bootstrap it does not collapse where every X run beats
/// every Y run (3 against 3: [0.50, 1.00], where the bootstrap says [1.00, 1.00]). Simulated with
/// normal runs (tests, 300 data sets each), it covers 95 % at P = 0.92 over 6 strata of 3 against 3,
/// where the bootstrap covers 84 %, and 97 % at P = 0.98 in one such stratum, where the bootstrap
/// covers 11 %. None without strata.
pub fn improvement_score_interval(estimate: f64, sizes: &[(usize, usize)], confidence: f64) -> Option<(f64, f64)> {
    if sizes.is_empty() || sizes.iter().any(|&(m, n)| m == 0 || n == 0) || !estimate.is_finite() {
        return None;
    }
    let z = normal_quantile(1.0 - (1.0 - confidence) / 2.0);
    let strata = sizes.len() as f64;
    let variance = |t: f64| -> f64 {
        sizes
            .iter()
            .map(|&(m, n)| {
                let (m, n) = (m as f64, n as f64);
                let star = (m + n) / 2.0 - 1.0;
                t * (1.0 - t) / (m * n) * (1.0 + star * ((1.0 - t) / (2.0 - t) + t / (1.0 + t)))
            })
            .sum::<f64>()
            / (strata * strata)
    };
    let outside = |t: f64| (estimate - t).powi(2) > z * z * variance(t);
    let estimate = estimate.clamp(0.0, 1.0);
    // Each bound by bisection between the estimate (inside) and the end of [0, 1] it faces.
    let bound = |end: f64| {
        if !outside(end) {
            return end;
        }
        let (mut inside, mut out) = (estimate, end);
        for _ in 0..100 {
            let mid = 0.5 * (inside + out);
            if outside(mid) { out = mid } else { inside = mid }
        }
        inside
    };
    Some((bound(0.0), bound(1.0)))
}

/// The most splits of one stratum [`permutation_p`] enumerates; beyond, it samples permutations.
const MAX_ENUMERATED: u64 = 100_000;

/// A statistic of a labelled split: per stratum the runs labelled A and those labelled B.
pub type SplitStatistic<'a> = &'a dyn Fn(&[(Vec<f64>, Vec<f64>)]) -> f64;

/// The two-sided permutation p-value of "the labels A and B do not matter" for `statistic` (large
/// = extreme): the labels are permuted within each stratum. A single stratum of up to 100,000 splits
/// is enumerated exactly (3 seeds against 3: 20 splits, so no p below 0.1); otherwise
/// `bootstrap.resamples` random permutations, p = (1 + at least as extreme) / (1 + permutations).
/// Unlike a bootstrap p-value it does not shrink the spread of a handful of seeds.
pub fn permutation_p(strata: &[(&[f64], &[f64])], statistic: SplitStatistic, bootstrap: &Bootstrap, label: &str) -> f64 {
    let observed: Vec<(Vec<f64>, Vec<f64>)> = strata.iter().map(|(a, b)| (a.to_vec(), b.to_vec())).collect();
    let threshold = statistic(&observed) * (1.0 - 1e-12) - 1e-15; // ties count as extreme
    if let [(a, b)] = strata {
        let pooled: Vec<f64> = a.iter().chain(b.iter()).copied().collect();
        if let Some(splits) = combinations(pooled.len(), a.len()).filter(|&c| c <= MAX_ENUMERATED) {
            let mut extreme = 0usize;
            let mut chosen: Vec<usize> = (0..a.len()).collect();
            loop {
                let in_a: Vec<bool> = (0..pooled.len()).map(|i| chosen.contains(&i)).collect();
                let side_a: Vec<f64> = (0..pooled.len()).filter(|&i| in_a[i]).map(|i| pooled[i]).collect();
                let side_b: Vec<f64> = (0..pooled.len()).filter(|&i| !in_a[i]).map(|i| pooled[i]).collect();
                if statistic(&[(side_a, side_b)]) >= threshold {
                    extreme += 1;
                }
                if !next_combination(&mut chosen, pooled.len()) {
                    break;
                }
            }
            return extreme as f64 / splits as f64;
        }
    }
    let mut rng = SplitMix64::new(stream_seed(bootstrap.seed, &format!("{label}/permutation")));
    let permutations = bootstrap.resamples.max(1);
    let mut extreme = 0usize;
    let mut split: Vec<(Vec<f64>, Vec<f64>)> = observed.clone();
    for _ in 0..permutations {
        for ((a, b), (sa, sb)) in strata.iter().zip(split.iter_mut()) {
            let mut pooled: Vec<f64> = a.iter().chain(b.iter()).copied().collect();
            for i in (1..pooled.len()).rev() {
                pooled.swap(i, rng.below(i + 1));
            }
            sa.copy_from_slice(&pooled[..a.len()]);
            sb.copy_from_slice(&pooled[a.len()..]);
        }
        if statistic(&split) >= threshold {
            extreme += 1;
        }
    }
    (1 + extreme) as f64 / (1 + permutations) as f64
}

/// n choose k, or None past u64.
fn combinations(n: usize, k: usize) -> Option<u64> {
    let k = k.min(n - k);
    let mut c: u64 = 1;
    for i in 0..k {
        c = c.checked_mul((n - i) as u64)? / (i as u64 + 1);
    }
    Some(c)
}

/// The next k-subset of 0..n in lexicographic order; false after the last.
fn next_combination(chosen: &mut [usize], n: usize) -> bool {
    let k = chosen.len();
    for i in (0..k).rev() {
        if chosen[i] < n - k + i {
            chosen[i] += 1;
            for j in i + 1..k {
                chosen[j] = chosen[j - 1] + 1;
            }
            return true;
        }
    }
    false
}

/// Holm's step-down adjustment of a family of p-values (controls the family-wise error rate):
/// the k-th smallest times (m − k + 1), made monotone, capped at 1; returned in the input order.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (k, &i) in order.iter().enumerate() {
        running = running.max(((m - k) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// The probability of improvement of X over Y, averaged over the strata where both have values
/// (here: the state representations both action representations were run with). Returns the
/// probability and the number of strata it averages.
pub fn probability_of_improvement(pairs: &[(&[f64], &[f64])]) -> Option<(f64, usize)> {
    let per_stratum: Vec<f64> = pairs.iter().filter_map(|(x, y)| prob_greater(x, y)).collect();
    Some((mean(&per_stratum)?, per_stratum.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_is_deterministic_and_covers_the_range() {
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        let xs: Vec<u64> = (0..5).map(|_| a.next_u64()).collect();
        let ys: Vec<u64> = (0..5).map(|_| b.next_u64()).collect();
        assert_eq!(xs, ys);
        // The reference values of SplitMix64 seeded with 0.
        let mut z = SplitMix64::new(0);
        assert_eq!(z.next_u64(), 0xE220_A839_7B1D_CDAF);
        let mut seen = [0usize; 5];
        for _ in 0..10_000 {
            seen[a.below(5)] += 1;
        }
        assert!(seen.iter().all(|&n| n > 1_800 && n < 2_200), "{seen:?}");
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(median(&v), Some(2.5));
        assert_eq!(quartiles(&v), Some((1.75, 3.25)));
        assert_eq!(quantile(&[5.0], 0.9), Some(5.0));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn iqm_is_the_mean_of_the_middle_half() {
        // ⌊8/4⌋ = 2 dropped at each end: the outlier 100 does not count.
        assert_eq!(iqm(&[100.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), Some(3.5));
        assert_eq!(iqm(&[1.0, 2.0, 3.0]), Some(2.0), "fewer than 4 values: nothing dropped");
        assert_eq!(iqm(&[2.0]), Some(2.0));
        assert_eq!(iqm(&[]), None);
        // 10 values: 2 dropped at each end, the mean of the middle 6.
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(iqm(&v), Some(5.5));
    }

    #[test]
    fn bootstrap_interval_is_reproducible_and_holds_the_mean() {
        let data: Vec<f64> = (0..40).map(|i| ((i * 37) % 17) as f64 / 17.0).collect();
        let boot = Bootstrap { resamples: 2000, confidence: 0.95, seed: 42 };
        let a = boot.interval(&[&data], Statistic::MeanOfMeans, "cell").unwrap();
        let b = boot.interval(&[&data], Statistic::MeanOfMeans, "cell").unwrap();
        assert_eq!(a, b, "same seed and label, same interval");
        let m = mean(&data).unwrap();
        assert!(a.0 < m && m < a.1, "{a:?} holds {m}");
        // Roughly ±1.96 standard errors.
        let sd = (data.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (data.len() - 1) as f64).sqrt();
        let half = 1.96 * sd / (data.len() as f64).sqrt();
        assert!(((a.1 - a.0) / 2.0 - half).abs() < 0.25 * half, "{a:?} vs ±{half}");
        let other = Bootstrap { seed: 43, ..boot }.interval(&[&data], Statistic::MeanOfMeans, "cell").unwrap();
        assert_ne!(a, other, "another seed, another stream");
    }

    #[test]
    fn welch_intervals_are_student_t() {
        let data: Vec<f64> = (0..40).map(|i| ((i * 37) % 17) as f64 / 17.0).collect();
        let m = mean(&data).unwrap();
        let a = welch_interval(m, &[(1.0, &data)], 0.95).unwrap();
        let sd = (data.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (data.len() - 1) as f64).sqrt();
        let half = t_quantile(0.975, 39.0) * sd / (data.len() as f64).sqrt();
        assert!((a.0 - (m - half)).abs() < 1e-12 && (a.1 - (m + half)).abs() < 1e-12, "{a:?} vs {m} ± {half}");
        // Three seeds in a cell: ± t(2) s/√3 = ± 4.30 s/√3, wider than the seeds' range here.
        let three = [0.7125, 0.95625, 0.975];
        let (lo, hi) = welch_interval(mean(&three).unwrap(), &[(1.0, &three)], 0.95).unwrap();
        assert!(lo < 0.7125 - 0.1 && hi > 1.0, "({lo}, {hi})");
        // Two cells of equal spread and size: ν = 2(n − 1), the pooled t.
        let (x, y) = ([0.1, 0.2, 0.3], [0.5, 0.6, 0.7]);
        let (lo, hi) = welch_interval(0.4, &[(0.5, &x), (0.5, &y)], 0.95).unwrap();
        let half = t_quantile(0.975, 4.0) * (0.5f64.powi(2) * 2.0 * 0.01 / 3.0).sqrt();
        assert!((hi - lo - 2.0 * half).abs() < 1e-12, "({lo}, {hi}) vs ±{half}");
        assert_eq!(welch_interval(1.0, &[(1.0, &[1.0, 1.0, 1.0])], 0.95), Some((1.0, 1.0)), "a constant cell: a point");
        assert_eq!(welch_interval(0.5, &[(1.0, &[0.5])], 0.95), None, "one run: no spread, no interval");
    }

    #[test]
    fn clopper_pearson_intervals_match_scipy() {
        // scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact").
        for (k, n, lo, hi) in [
            (480u64, 480u64, 0.992344290_f64, 1.0_f64),
            (0, 160, 0.0, 0.022791749),
            (15_838, 15_840, 0.999543971, 0.999984709),
            (7, 10, 0.347547150, 0.933260489),
        ] {
            let (l, h) = clopper_pearson(k, n, 0.95);
            assert!((l - lo).abs() < 1e-8 && (h - hi).abs() < 1e-8, "{k}/{n}: ({l}, {h}) vs ({lo}, {hi})");
        }
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // Student's t, two-sided 95 % (p = 0.975) and 90 % (p = 0.95), from standard tables.
        for (df, p, t) in [(1.0, 0.975, 12.706_205), (2.0, 0.975, 4.302_653), (5.0, 0.975, 2.570_582), (12.0, 0.975, 2.178_813),
            (30.0, 0.975, 2.042_272), (3.0, 0.95, 2.353_363), (1e6, 0.975, 1.959_966)] {
            assert!((t_quantile(p, df) - t).abs() < 2e-5, "t({df}, {p}) = {} not {t}", t_quantile(p, df));
        }
    }

    #[test]
    fn normal_quantiles_match_the_tables() {
        for (p, z) in [(0.975, 1.959_964), (0.95, 1.644_854), (0.5, 0.0), (0.995, 2.575_829), (0.025, -1.959_964)] {
            assert!((normal_quantile(p) - z).abs() < 2e-6, "z({p}) = {} not {z}", normal_quantile(p));
        }
    }

    /// Newcombe's score interval for P(X > Y): its bounds solve (θ̂ − θ)² = z² V(θ), it is symmetric
    /// under swapping X and Y, and it stays wide where the runs separate completely.
    #[test]
    fn the_score_interval_of_an_improvement_solves_newcombes_equation() {
        let z = normal_quantile(0.975);
        let v = |t: f64, m: f64, n: f64| t * (1.0 - t) / (m * n) * (1.0 + ((m + n) / 2.0 - 1.0) * ((1.0 - t) / (2.0 - t) + t / (1.0 + t)));
        // 3 runs beating 3: [~0.50, 1].
        let (lo, hi) = improvement_score_interval(1.0, &[(3, 3)], 0.95).unwrap();
        assert_eq!(hi, 1.0);
        assert!(((1.0 - lo).powi(2) - z * z * v(lo, 3.0, 3.0)).abs() < 1e-9 && lo > 0.45 && lo < 0.55, "{lo}");
        // An interior estimate, two strata of unequal sizes: both bounds on the equation.
        let (est, sizes) = (0.7, [(3usize, 5usize), (4, 4)]);
        let (lo, hi) = improvement_score_interval(est, &sizes, 0.95).unwrap();
        let var = |t: f64| (v(t, 3.0, 5.0) + v(t, 4.0, 4.0)) / 4.0;
        for b in [lo, hi] {
            assert!(((est - b).powi(2) - z * z * var(b)).abs() < 1e-9, "{b}");
        }
        assert!(lo < est && est < hi);
        let (rlo, rhi) = improvement_score_interval(1.0 - est, &sizes, 0.95).unwrap();
        assert!((rlo - (1.0 - hi)).abs() < 1e-9 && (rhi - (1.0 - lo)).abs() < 1e-9, "symmetric");
        // More runs, a narrower interval; no strata, none.
        let (lo6, _) = improvement_score_interval(1.0, &[(3, 3); 6], 0.95).unwrap();
        assert!(lo6 > lo.max(0.55) && lo6 < 1.0, "{lo6}");
        assert_eq!(improvement_score_interval(0.5, &[], 0.95), None);
        // Through `Bootstrap::improvement`: the bootstrap collapses, the score interval does not.
        let b = Bootstrap { resamples: 500, confidence: 0.95, seed: 3 };
        let imp = b.improvement(&[(&[0.9, 0.8, 0.95][..], &[0.1, 0.2, 0.3][..])], "sep").unwrap();
        assert_eq!(imp.ci, Some((1.0, 1.0)));
        assert_eq!(imp.score, improvement_score_interval(1.0, &[(3, 3)], 0.95));
    }

    /// Normal runs, X shifted by δ (true P(X > Y) = Φ(δ/√2)): the score interval covers about what it
    /// says at 3 runs a side, where the percentile bootstrap does not — least where P is near 1.
    #[test]
    fn at_three_runs_a_side_the_score_interval_covers_and_the_bootstrap_less() {
        let mut rng = SplitMix64::new(11);
        let mut normal = || {
            let (u, v) = (((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64, (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        };
        let boot = Bootstrap { resamples: 400, confidence: 0.95, seed: 5 };
        let phi = |x: f64| 1.0 - 0.5 * erfc(x / std::f64::consts::SQRT_2);
        for (strata, delta) in [(6usize, 2.0f64), (1, 3.0)] {
            let truth = phi(delta / std::f64::consts::SQRT_2);
            let trials = 300;
            let (mut score, mut bootstrap) = (0, 0);
            for trial in 0..trials {
                let data: Vec<(Vec<f64>, Vec<f64>)> =
                    (0..strata).map(|_| ((0..3).map(|_| delta + normal()).collect(), (0..3).map(|_| normal()).collect())).collect();
                let pairs: Vec<(&[f64], &[f64])> = data.iter().map(|(x, y)| (x.as_slice(), y.as_slice())).collect();
                let imp = boot.improvement(&pairs, &format!("coverage/{trial}")).unwrap();
                let holds = |ci: Option<(f64, f64)>| ci.is_some_and(|(lo, hi)| lo <= truth && truth <= hi);
                score += holds(imp.score) as usize;
                bootstrap += holds(imp.ci) as usize;
            }
            let (score, bootstrap) = (score as f64 / trials as f64, bootstrap as f64 / trials as f64);
            assert!(score >= 0.9, "{strata} strata, P = {truth:.2}: score interval covers {score}");
            assert!(bootstrap < score - 0.05, "{strata} strata, P = {truth:.2}: bootstrap {bootstrap} vs score {score}");
        }
    }

    /// Normal noise around known means, many data sets: how often each interval holds the truth.
    fn coverage(cells: usize, seeds: usize, interval: &dyn Fn(&[&[f64]], &str) -> (f64, f64)) -> f64 {
        let mut rng = SplitMix64::new(7);
        let mut normal = || {
            let (u, v) = (((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64, (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        };
        let trials = 400;
        let mut held = 0;
        for trial in 0..trials {
            let data: Vec<Vec<f64>> = (0..cells).map(|c| (0..seeds).map(|_| c as f64 + normal()).collect()).collect();
            let views: Vec<&[f64]> = data.iter().map(|d| d.as_slice()).collect();
            let truth = (0..cells).map(|c| c as f64).sum::<f64>() / cells as f64;
            let (lo, hi) = interval(&views, &format!("trial {trial}"));
            held += usize::from(lo <= truth && truth <= hi);
        }
        held as f64 / trials as f64
    }

    #[test]
    fn at_three_seeds_a_cell_the_t_interval_covers_what_it_says_and_the_bootstrap_less() {
        let boot = Bootstrap { resamples: 1000, ..Bootstrap::default() };
        let welch = |views: &[&[f64]], _: &str| {
            let k = views.len() as f64;
            let parts: Vec<(f64, &[f64])> = views.iter().map(|v| (1.0 / k, *v)).collect();
            welch_interval(Statistic::MeanOfMeans.of(views).unwrap(), &parts, 0.95).unwrap()
        };
        let bootstrap = |views: &[&[f64]], label: &str| boot.interval(views, Statistic::MeanOfMeans, label).unwrap();
        // One cell of three seeds, and a marginal mean over six: the t interval holds ~95 % (measured
        // 93–97 % here), the report's percentile bootstrap ~75 % and ~85 % — which the summary says.
        for cells in [1, 6] {
            let (t, p) = (coverage(cells, 3, &welch), coverage(cells, 3, &bootstrap));
            assert!(t >= 0.92, "{cells} cell(s): t interval held the truth in {t}");
            assert!(p < t - 0.05, "{cells} cell(s): the bootstrap held it in {p}, the t interval in {t}");
        }
    }

    #[test]
    fn the_rescaled_bootstrap_mean_has_the_unbiased_variance() {
        // For a draw from the residuals rescaled by √(n/(n−1)), the variance over many draws is s²/n.
        let values = [0.2, 0.5, 0.9];
        let (m, s2) = (mean(&values).unwrap(), values.iter().map(|v| (v - 0.5333333333333333_f64).powi(2)).sum::<f64>() / 2.0);
        let mut rng = SplitMix64::new(3);
        let draws: Vec<f64> = (0..200_000).map(|_| resampled_mean(&values, &mut rng)).collect();
        let dm = mean(&draws).unwrap();
        let var = draws.iter().map(|d| (d - dm).powi(2)).sum::<f64>() / draws.len() as f64;
        assert!((dm - m).abs() < 2e-3, "{dm} vs {m}");
        assert!((var / (s2 / 3.0) - 1.0).abs() < 0.02, "variance {var} vs s²/n = {}", s2 / 3.0);
    }

    #[test]
    fn stratified_bootstrap_keeps_each_stratum_apart() {
        // Two strata far apart: resampling within each keeps the mean of means near 0.5; pooling
        // them would let a resample land near 0 or 1.
        let low = [0.0, 0.01, 0.02, 0.0];
        let high = [1.0, 0.99, 0.98, 1.0];
        let (lo, hi) = Bootstrap::default().interval(&[&low, &high], Statistic::MeanOfMeans, "m").unwrap();
        assert!(lo > 0.49 && hi < 0.51, "({lo}, {hi})");
        // Constant data: a zero-width interval at the value.
        assert_eq!(Bootstrap::default().interval(&[&[0.3, 0.3]], Statistic::PooledIqm, "c"), Some((0.3, 0.3)));
        assert_eq!(Bootstrap::default().interval(&[&[]], Statistic::MeanOfMeans, "e"), None);
    }

    #[test]
    fn rank_based_probability_equals_the_pairwise_count_with_ties() {
        let mut rng = SplitMix64::new(3);
        for _ in 0..200 {
            let x: Vec<f64> = (0..1 + rng.below(30)).map(|_| rng.below(6) as f64 / 5.0).collect();
            let y: Vec<f64> = (0..1 + rng.below(30)).map(|_| rng.below(6) as f64 / 5.0).collect();
            let mut wins = 0.0;
            for a in &x {
                for b in &y {
                    wins += if a > b { 1.0 } else if a == b { 0.5 } else { 0.0 };
                }
            }
            let pairwise = wins / (x.len() * y.len()) as f64;
            assert!((prob_greater(&x, &y).unwrap() - pairwise).abs() < 1e-12);
        }
    }

    /// The ranked counts give `prob_greater`'s value to the last bit, ties (and −0 = +0) included, for
    /// any relabelling and any resample; and the counted iqm bootstrap is the sorting one, bit for bit.
    #[test]
    fn counted_statistics_are_the_sorted_ones_to_the_last_bit() {
        let mut rng = SplitMix64::new(11);
        let value = |rng: &mut SplitMix64| match rng.below(8) {
            0 => -0.0,
            1 => 0.0,
            k => k as f64 / 7.0 - 0.4,
        };
        for _ in 0..300 {
            let x: Vec<f64> = (0..1 + rng.below(12)).map(|_| value(&mut rng)).collect();
            let y: Vec<f64> = (0..1 + rng.below(12)).map(|_| value(&mut rng)).collect();
            let r = RankedPair::new(&x, &y);
            let pooled: Vec<f64> = x.iter().chain(&y).copied().collect();
            let mut idx: Vec<usize> = (0..pooled.len()).collect();
            for i in (1..idx.len()).rev() {
                idx.swap(i, rng.below(i + 1));
            }
            let k = x.len();
            let (a, b): (Vec<f64>, Vec<f64>) = (idx[..k].iter().map(|&i| pooled[i]).collect(), idx[k..].iter().map(|&i| pooled[i]).collect());
            let rank_sum: u64 = idx[..k].iter().map(|&i| r.mid2[i]).sum();
            assert_eq!(r.with_x_rank_sum(rank_sum).to_bits(), prob_greater(&a, &b).unwrap().to_bits(), "{a:?} vs {b:?}");
            let (mut cx, mut cy) = (vec![0u64; x.len()], vec![0u64; y.len() + 1]);
            let (mut xb, mut yb) = (Vec::new(), Vec::new());
            for _ in 0..x.len() {
                let i = rng.below(x.len());
                cx[r.x_place[i]] += 1;
                xb.push(x[i]);
            }
            for _ in 0..y.len() {
                let j = rng.below(y.len());
                cy[r.y_place[j]] += 1;
                yb.push(y[j]);
            }
            assert_eq!(r.resampled(&cx, &mut cy).to_bits(), prob_greater(&xb, &yb).unwrap().to_bits());
        }
        // The iqm bootstrap against the sorting loop it replaced (same stream, same draws).
        let strata: Vec<Vec<f64>> = (0..3).map(|s| (0..5 + s).map(|_| value(&mut rng)).collect()).collect();
        let views: Vec<&[f64]> = strata.iter().map(|v| v.as_slice()).collect();
        let boot = Bootstrap { resamples: 500, confidence: 0.9, seed: 5 };
        let mut stream = SplitMix64::new(stream_seed(5, "iqm"));
        let mut draws: Vec<f64> = (0..500)
            .map(|_| {
                let drawn: Vec<f64> = views.iter().flat_map(|s| (0..s.len()).map(|_| s[stream.below(s.len())]).collect::<Vec<_>>()).collect();
                iqm(&drawn).unwrap()
            })
            .collect();
        draws.sort_by(f64::total_cmp);
        let tail = (1.0 - 0.9) / 2.0;
        let expected = (quantile_sorted(&draws, tail).unwrap(), quantile_sorted(&draws, 1.0 - tail).unwrap());
        assert_eq!(boot.interval(&views, Statistic::PooledIqm, "iqm"), Some(expected));
    }

    /// A profile band is read off one set of resamples: at every threshold the bootstrap of the
    /// per-stratum fractions above it (checked against the sum of indicator values, draw by draw), and,
    /// each resample's profile falling with τ, the band's ends fall with τ too.
    #[test]
    fn profile_bands_read_every_threshold_off_the_same_resamples() {
        let mut rng = SplitMix64::new(4);
        let strata: Vec<Vec<f64>> = (0..4).map(|s| (0..3 + s).map(|_| rng.below(11) as f64 / 10.0).collect()).collect();
        let views: Vec<&[f64]> = strata.iter().map(|v| v.as_slice()).collect();
        let taus: Vec<f64> = (0..21).map(|i| i as f64 / 20.0).collect();
        let boot = Bootstrap { resamples: 400, confidence: 0.9, seed: 3 };
        let bands = boot.profile_bands(&views, &taus, "p").expect("every stratum has two runs or more");
        let mut stream = SplitMix64::new(stream_seed(3, "p"));
        let mut draws = vec![Vec::new(); taus.len()];
        for _ in 0..400 {
            let drawn: Vec<Vec<f64>> = views.iter().map(|s| (0..s.len()).map(|_| s[stream.below(s.len())]).collect()).collect();
            for (t, &tau) in taus.iter().enumerate() {
                let fractions: Vec<f64> = drawn.iter().map(|d| d.iter().filter(|&&x| x > tau).count() as f64 / d.len() as f64).collect();
                draws[t].push(fractions.iter().sum::<f64>() / fractions.len() as f64);
            }
        }
        let tail = (1.0 - 0.9) / 2.0;
        for (t, d) in draws.iter_mut().enumerate() {
            d.sort_by(f64::total_cmp);
            let (lo, hi) = (quantile_sorted(d, tail).unwrap(), quantile_sorted(d, 1.0 - tail).unwrap());
            assert!((bands[t].0 - lo).abs() < 1e-12 && (bands[t].1 - hi).abs() < 1e-12, "τ = {}: {:?} vs {:?}", taus[t], bands[t], (lo, hi));
        }
        assert!(bands.windows(2).all(|w| w[1].0 <= w[0].0 && w[1].1 <= w[0].1), "{bands:?}");
        assert!(bands[0].1 > bands[20].0, "the band spans the profile's fall");
        assert_eq!(boot.profile_bands(&[&[0.5, 0.7], &[0.2]], &taus, "p"), None, "a stratum of one run: no band");
    }

    #[test]
    fn skipping_k_draws_is_making_them() {
        for k in [0u64, 1, 2, 7, 1000] {
            let (mut made, mut skipped) = (SplitMix64::new(42), SplitMix64::new(42));
            for _ in 0..k {
                made.below(5);
            }
            skipped.skip(k);
            assert_eq!(made.next_u64(), skipped.next_u64(), "k = {k}");
        }
    }

    /// The ranked paths of `improvement` (no NaN) and the general ones (a NaN in a run) agree where the
    /// NaN does not count: here a NaN-free comparison against the same one computed the slow way.
    #[test]
    fn the_ranked_improvement_is_the_general_one() {
        let mut rng = SplitMix64::new(2);
        let runs = |rng: &mut SplitMix64, n: usize| (0..n).map(|_| rng.below(10) as f64 / 9.0).collect::<Vec<f64>>();
        let cells: Vec<(Vec<f64>, Vec<f64>)> = (0..6).map(|_| (runs(&mut rng, 8), runs(&mut rng, 7))).collect();
        let pairs: Vec<(&[f64], &[f64])> = cells.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
        let boot = Bootstrap { resamples: 300, confidence: 0.95, seed: 9 };
        let exact = boot.improvement(&pairs, "cmp").unwrap();
        assert_eq!((exact.sampled, exact.p_value), (None, super::super::exact::improvement_p(&pairs).unwrap()));
        // Past the exact bound the p-value is sampled; its two paths agree to the bit.
        let fast = boot.computed_improvement_on(&pairs, "cmp", true, false).unwrap();
        assert_eq!((fast.probability, fast.ci, fast.sampled), (exact.probability, exact.ci, Some(300)));
        // The general path, step by step as it stood before the ranked one.
        let statistic = |split: &[(Vec<f64>, Vec<f64>)]| {
            let total: f64 = split.iter().map(|(x, y)| prob_greater(x, y).expect("non-empty")).sum();
            (total / split.len() as f64 - 0.5).abs()
        };
        assert_eq!(fast.p_value.to_bits(), permutation_p(&pairs, &statistic, &boot, "cmp").to_bits());
        let general = boot.computed_improvement_on(&pairs, "cmp", false, false).unwrap();
        assert_eq!((general.p_value.to_bits(), general.ci), (fast.p_value.to_bits(), fast.ci), "the benchmark's baseline");
        // Uneven sides, one run a side included (the permutation's skipped draws are |x| − 1 of them).
        for (nx, ny) in [(1, 5), (5, 1), (1, 1), (2, 2), (12, 3), (3, 12)] {
            let cells: Vec<(Vec<f64>, Vec<f64>)> = (0..4).map(|_| (runs(&mut rng, nx), runs(&mut rng, ny))).collect();
            let pairs: Vec<(&[f64], &[f64])> = cells.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
            let (ranked, general) = (boot.computed_improvement_on(&pairs, "sizes", true, false), boot.computed_improvement_on(&pairs, "sizes", false, false));
            let bits = |i: Option<Improvement>| i.map(|i| (i.probability.to_bits(), i.p_value.to_bits(), i.ci.map(|(a, b)| (a.to_bits(), b.to_bits()))));
            assert_eq!(bits(ranked), bits(general), "{nx} against {ny}");
        }
        let mut stream = SplitMix64::new(stream_seed(9, "cmp"));
        let mut draws: Vec<f64> = (0..300)
            .map(|_| {
                let total: f64 = pairs
                    .iter()
                    .map(|(x, y)| {
                        let xb: Vec<f64> = (0..x.len()).map(|_| x[stream.below(x.len())]).collect();
                        let yb: Vec<f64> = (0..y.len()).map(|_| y[stream.below(y.len())]).collect();
                        prob_greater(&xb, &yb).unwrap()
                    })
                    .fold(0.0, |a, b| a + b);
                total / pairs.len() as f64
            })
            .collect();
        draws.sort_by(f64::total_cmp);
        let tail = (1.0 - 0.95) / 2.0; // as `improvement` computes it (not the literal 0.025: one ulp apart)
        assert_eq!(fast.ci, Some((quantile_sorted(&draws, tail).unwrap(), quantile_sorted(&draws, 1.0 - tail).unwrap())));
        // With a NaN in one run the general path answers (P treats NaN as neither above nor below).
        let mut with_nan = cells.clone();
        with_nan[0].0[0] = f64::NAN;
        let pairs: Vec<(&[f64], &[f64])> = with_nan.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
        assert!(boot.improvement(&pairs, "cmp").is_some());
    }

    #[test]
    fn improvement_intervals_hold_the_estimate_and_separate_only_real_differences() {
        let b = Bootstrap { resamples: 4000, confidence: 0.95, seed: 1 };
        let better: Vec<f64> = (0..10).map(|i| 0.8 + 0.01 * i as f64).collect();
        let worse: Vec<f64> = (0..10).map(|i| 0.3 + 0.01 * i as f64).collect();
        let mixed: Vec<f64> = (0..10).map(|i| 0.805 + 0.01 * i as f64).collect(); // interleaved with `better`
        let clear = b.improvement(&[(&better, &worse), (&better, &worse)], "t").unwrap();
        assert_eq!((clear.probability, clear.strata), (1.0, 2));
        assert_eq!(clear.ci, Some((1.0, 1.0)));
        assert!(clear.p_value <= 2.0 / 4001.0, "{clear:?}");
        let same = b.improvement(&[(&better, &mixed)], "t").unwrap();
        let (lo, hi) = same.ci.unwrap();
        assert!(lo <= same.probability && same.probability <= hi);
        assert!(lo < 0.5 && hi > 0.5 && same.p_value > 0.05, "{same:?}");
        let again = b.improvement(&[(&better, &mixed)], "t").unwrap();
        assert_eq!(same, again, "seeded");
    }

    #[test]
    fn one_seed_per_cell_gives_no_interval_and_never_a_corrected_claim() {
        // Six states, one run a side in each, X ahead in five: the bootstrap of single runs would
        // call this certain (an interval [0.83, 0.83], p = 1/resamples). The permutation test
        // knows six coin flips: P(|P − ½| ≥ 1/3) is 14/64 under "the label does not matter".
        let b = Bootstrap::default();
        let x = [[0.9], [0.8], [0.7], [0.6], [0.5], [0.1]];
        let y = [[0.1], [0.2], [0.3], [0.4], [0.45], [0.2]];
        let pairs: Vec<(&[f64], &[f64])> = x.iter().zip(&y).map(|(a, c)| (a.as_slice(), c.as_slice())).collect();
        let imp = b.improvement(&pairs, "one-seed").unwrap();
        assert!((imp.probability - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(imp.ci, None, "no bootstrap interval from single runs");
        // The score interval speaks for them: six coins of variance θ(1 − θ), wide.
        let (lo, hi) = imp.score.expect("a score interval for single runs");
        assert!(lo < 0.6 && hi > 0.95 && hi <= 1.0 && lo < imp.probability, "{:?}", imp.score);
        assert!((imp.p_value - 14.0 / 64.0).abs() < 0.03, "{imp:?}");
        // Even all six ahead: 2/64 before any correction — never a claim after Holm over 21 pairs.
        let ahead: Vec<(&[f64], &[f64])> = x.iter().zip(&y).map(|(a, _)| (a.as_slice(), &[0.0][..])).collect();
        let all = b.improvement(&ahead, "all-ahead").unwrap();
        assert!(all.p_value > 0.02 && holm(&[all.p_value; 21])[0] >= 0.05, "{all:?}");
        // Summaries: a cell of one run among cells of three has no interval either.
        let three = [0.1, 0.5, 0.9];
        assert!(!resamplable(&[&three, &[0.4]]));
        assert_eq!(b.seed_interval(&[&three, &[0.4]], Statistic::MeanOfMeans, "m"), None);
        assert!(b.seed_interval(&[&three, &three], Statistic::MeanOfMeans, "m").is_some());
        assert!(!resamplable(&[&[]]));
    }

    #[test]
    fn combinations_enumerate_every_split_once() {
        assert_eq!(combinations(6, 3), Some(20));
        let mut chosen = vec![0, 1, 2];
        let mut seen = 1;
        while next_combination(&mut chosen, 6) {
            seen += 1;
        }
        assert_eq!(seen, 20);
    }

    #[test]
    fn holm_matches_the_textbook_example() {
        // p = 0.01, 0.04, 0.03, 0.005 (m = 4): sorted 0.005·4, 0.01·3, 0.03·2, 0.04·1 → 0.02, 0.03, 0.06, 0.06.
        assert_eq!(holm(&[0.01, 0.04, 0.03, 0.005]), vec![0.03, 0.06, 0.06, 0.02]);
        assert_eq!(holm(&[0.5, 0.9]), vec![1.0, 1.0]);
        assert!(holm(&[]).is_empty());
    }

    #[test]
    fn probability_of_improvement_of_a_clearly_better_set_is_one() {
        let better = [0.9, 0.95, 0.85, 0.92];
        let worse = [0.1, 0.2, 0.15, 0.05];
        assert_eq!(prob_greater(&better, &worse), Some(1.0));
        assert_eq!(prob_greater(&worse, &better), Some(0.0));
        assert_eq!(prob_greater(&[0.5], &[0.5]), Some(0.5), "ties count half");
        let (p, strata) = probability_of_improvement(&[(&better, &worse), (&better, &worse[..2])]).unwrap();
        assert!((p - 1.0).abs() < 1e-12 && strata == 2);
        // Overlapping sets: 0.5 when identical, in between otherwise.
        let (p, _) = probability_of_improvement(&[(&better, &better)]).unwrap();
        assert!((p - 0.5).abs() < 1e-12);
        assert_eq!(probability_of_improvement(&[(&better, &[])]), None);
    }
}
