//! Exact permutation p-values and the metrics as the counts they are.
//!
//! A permutation test asks how often a relabelling of the runs within each stratum (cell) gives a
//! statistic at least as extreme as the observed one. This module counts every relabelling instead
//! of sampling them, so a p-value is a function of the data alone: no random stream, no floor of
//! 1/(B + 1), and ties are ties because everything compared is an integer.
//!
//! Both statistics the report tests are sums over strata of an integer function of "the sum of the
//! values labelled X" in that stratum:
//! - the probability of improvement, |mean over strata of P(X > Y) − ½|: a stratum's P is its
//!   Mann–Whitney U over |x|·|y|, and U is the X runs' sum of (twice) midranks less a constant;
//! - the difference of means, |mean over strata of (mean B − mean A)|, where the runs' values are
//!   counts over one denominator ([`counts`]). The paper's metrics are: successful evaluation episodes
//!   out of the episodes, and (the sparse reward of −1 a step) the steps short of the goal out of the
//!   steps.
//!
//! Each stratum's distribution of the labelled sum comes from counting subsets by size and sum
//! (dynamic programming over its runs), the strata's total from convolving them, and the two tails
//! from running sums taken from each end (so a p of 1e-8 keeps its digits). The work is bounded by
//! [`MAX_WORK`] elementary steps (not timed by a benchmark; `make figures`, every committed report with exact p-values, took ~5 s on the 2-core EPYC); beyond it the functions return None and the caller
//! samples permutations and says so. Every sweep of a few seeds a cell is far inside the bound.
//!
//! Reference tests: beside this module's unit tests, python_workers/tests/test_report_statistics.py
//! recomputes the report's numbers independently (itertools and Fractions: every exact permutation and sign-flip p-value) from the real `lierl report`'s output and
//! from the committed figures.

/// The most elementary steps (additions of the counting and the convolution) an exact p-value may take.
pub const MAX_WORK: f64 = 2e9;

/// The largest denominator [`fraction`] looks for in one value (a metric's episodes × evaluations,
/// or episodes × steps), and the largest common one [`counts`] takes.
const MAX_DENOMINATOR: u64 = 1_000_000;
const MAX_COMMON_DENOMINATOR: u64 = 1_000_000_000;

/// How far a value may lie from its fraction, relative to it, and still be taken as it: the rounding
/// of a mean of means (a few ulp). A real value that is no such fraction is moved at most this far
/// (and only where one of its convergents happens to lie this close, rarely), which no printed digit
/// and no comparison of two runs' counts can see.
const TOLERANCE: f64 = 8.0 * f64::EPSILON;

/// The fraction p/q (q ≤ `max_q`) that `v` is, to [`TOLERANCE`], by its continued fraction; None
/// for a value that is none of them (a dense reward, NaN).
pub fn fraction(v: f64, max_q: u64) -> Option<(i64, u64)> {
    if !v.is_finite() || v.abs() > 1e9 {
        return None;
    }
    let close = |p: i64, q: u64| (v - p as f64 / q as f64).abs() <= TOLERANCE * v.abs();
    let (mut p0, mut q0, mut p1, mut q1): (i128, i128, i128, i128) = (0, 1, 1, 0);
    let mut x = v;
    for _ in 0..64 {
        let a = x.floor();
        let (p2, q2) = (a as i128 * p1 + p0, a as i128 * q1 + q0);
        if q2 > max_q as i128 {
            return None;
        }
        if close(p2 as i64, q2 as u64) {
            return Some((p2 as i64, q2 as u64));
        }
        let rest = x - a;
        if rest <= 0.0 {
            return None;
        }
        (p0, q0, p1, q1) = (p1, q1, p2, q2);
        x = 1.0 / rest;
    }
    None
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

fn lcm(a: u64, b: u64) -> Option<u64> {
    (a / gcd(a, b)).checked_mul(b)
}

/// The values as whole counts over one denominator D: (the counts, D), D the least that serves, or
/// None where a value is not a fraction of at most `MAX_DENOMINATOR` (see [`fraction`]).
pub fn counts(groups: &[&[f64]]) -> Option<(Vec<Vec<i64>>, u64)> {
    let mut denominator = 1u64;
    for v in groups.iter().flat_map(|g| g.iter()) {
        let (_, q) = fraction(*v, MAX_DENOMINATOR)?;
        denominator = lcm(denominator, q).filter(|&d| d <= MAX_COMMON_DENOMINATOR)?;
    }
    let whole = groups.iter().map(|g| g.iter().map(|v| (v * denominator as f64).round() as i64).collect()).collect();
    Some((whole, denominator))
}

/// The mean of values that are counts over one denominator, as one division of two integers (so
/// runs of equal counts get equal bits, however their rates were summed); the float mean otherwise.
pub fn mean_of_counts(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    match counts(&[values]) {
        Some((whole, d)) => Some(whole[0].iter().sum::<i64>() as f64 / (d as f64 * values.len() as f64)),
        None => Some(values.iter().sum::<f64>() / values.len() as f64),
    }
}

/// A value as its fraction, divided once: the same bits for the same count however it was computed.
pub fn as_fraction(v: f64) -> f64 {
    match fraction(v, MAX_DENOMINATOR) {
        Some((p, q)) => p as f64 / q as f64,
        None => v,
    }
}

/// A distribution over the integers `offset ..= offset + mass.len() − 1`.
#[derive(Debug, Clone)]
struct Distribution {
    offset: i64,
    mass: Vec<f64>,
}

/// Over the C(n, k) equally likely ways to label k of `values`, the distribution of the labelled
/// values' sum; None past the budget of work (which it draws down).
fn labelled_sum(values: &[i64], k: usize, budget: &mut f64) -> Option<Distribution> {
    let low = *values.iter().min()?;
    let shifted: Vec<usize> = values.iter().map(|v| usize::try_from(v - low).ok()).collect::<Option<_>>()?;
    let mut largest = shifted.clone();
    largest.sort_unstable_by(|a, b| b.cmp(a));
    let width = largest.iter().take(k).sum::<usize>() + 1;
    let work = (values.len() * k.max(1)) as f64 * width as f64;
    if work > *budget {
        return None;
    }
    *budget -= work;
    // ways[j][s]: the subsets of j of the runs so far whose shifted values sum to s (whole numbers,
    // exact in f64 below 2^53).
    let mut ways = vec![vec![0f64; width]; k + 1];
    ways[0][0] = 1.0;
    for (i, &v) in shifted.iter().enumerate() {
        for j in (1..=k.min(i + 1)).rev() {
            let (below, here) = ways.split_at_mut(j);
            let (from, to) = (&below[j - 1], &mut here[0]);
            for s in 0..width.saturating_sub(v) {
                if from[s] != 0.0 {
                    to[s + v] += from[s];
                }
            }
        }
    }
    let total: f64 = ways[k].iter().sum();
    let mass = ways[k].iter().map(|w| w / total).collect();
    Some(Distribution { offset: low * k as i64, mass })
}

/// The distribution of `acc + factor · d` for independent acc and d.
fn add_scaled(acc: &Distribution, d: &Distribution, factor: i64, budget: &mut f64) -> Option<Distribution> {
    let support: Vec<(usize, f64)> = d.mass.iter().copied().enumerate().filter(|(_, m)| *m != 0.0).collect();
    let len = acc.mass.len() + factor as usize * (d.mass.len() - 1);
    let work = support.len() as f64 * acc.mass.len() as f64 + len as f64;
    if work > *budget {
        return None;
    }
    *budget -= work;
    let mut mass = vec![0f64; len];
    for (i, q) in support {
        let shift = factor as usize * i;
        for (w, &p) in acc.mass.iter().enumerate() {
            mass[shift + w] += p * q;
        }
    }
    Some(Distribution { offset: acc.offset + factor * d.offset, mass })
}

/// One stratum's part of a statistic T = Σ factor · S − constant: the stratum's runs (as integers),
/// how many of them carry the label, and the sum of the values that actually carry it.
struct Part {
    values: Vec<i64>,
    labelled: usize,
    observed: i64,
    factor: i64,
}

/// P(|T| ≥ |T observed|) over every relabelling within each part, T = Σ factor · S − constant with
/// S a part's labelled sum; None past [`MAX_WORK`].
fn two_sided(parts: &[Part], constant: i128) -> Option<f64> {
    if parts.is_empty() {
        return None;
    }
    let observed: i128 = parts.iter().map(|p| p.factor as i128 * p.observed as i128).sum::<i128>() - constant;
    if observed == 0 {
        return Some(1.0);
    }
    let g = parts.iter().fold(0u64, |g, p| gcd(g, p.factor.unsigned_abs())).max(1) as i64;
    let mut budget = MAX_WORK;
    let dists: Vec<(Distribution, i64)> = parts
        .iter()
        .map(|p| Some((labelled_sum(&p.values, p.labelled, &mut budget)?, p.factor / g)))
        .collect::<Option<_>>()?;
    if dists.iter().any(|(_, f)| *f <= 0) {
        return None;
    }
    // All but the last convolved (W, in units of g); the last is summed over its support against
    // W's running sums, so T = g·(W + f·s) − constant never needs its own array.
    let (last, rest) = dists.split_last().expect("non-empty");
    let mut acc = Distribution { offset: 0, mass: vec![1.0] };
    for (d, f) in rest {
        acc = add_scaled(&acc, d, *f, &mut budget)?;
    }
    let n = acc.mass.len();
    let mut from_below = vec![0f64; n + 1]; // from_below[i] = P(W < offset + i)
    for i in 0..n {
        from_below[i + 1] = from_below[i] + acc.mass[i];
    }
    let mut from_above = vec![0f64; n + 1]; // from_above[i] = P(W ≥ offset + i)
    for i in (0..n).rev() {
        from_above[i] = from_above[i + 1] + acc.mass[i];
    }
    let (g, big) = (g as i128, observed.abs());
    let index = |w: i128| (w - acc.offset as i128).clamp(0, n as i128) as usize;
    let mut p = 0.0;
    let (d, f) = last;
    for (i, &q) in d.mass.iter().enumerate().filter(|(_, q)| **q != 0.0) {
        let shift = g * (*f as i128) * (d.offset as i128 + i as i128) - constant; // T = g·W + shift
        // g·W + shift ≥ big  ⇔  W ≥ ceil((big − shift)/g);  g·W + shift ≤ −big  ⇔  W ≤ floor((−big − shift)/g).
        let high = (big - shift).div_euclid(g) + i128::from((big - shift).rem_euclid(g) != 0);
        let low = (-big - shift).div_euclid(g);
        p += q * (from_above[index(high)] + from_below[index(low + 1)]);
    }
    Some(p.min(1.0))
}

/// Twice the midrank (1-based, ties by `==`) of every pooled value, x's first: whole numbers.
pub(crate) fn midranks2(pooled: &[f64]) -> Vec<i64> {
    let mut order: Vec<usize> = (0..pooled.len()).collect();
    order.sort_by(|&a, &b| pooled[a].total_cmp(&pooled[b]));
    let mut mid2 = vec![0i64; pooled.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start;
        while end + 1 < order.len() && pooled[order[end + 1]] == pooled[order[start]] {
            end += 1;
        }
        for &i in &order[start..=end] {
            mid2[i] = (start + end + 2) as i64;
        }
        start = end + 1;
    }
    mid2
}

/// The exact two-sided permutation p-value of "P(X > Y) averaged over the strata is ½", the labels
/// permuted within each stratum; None where a stratum is empty on a side, a value is NaN, or past
/// [`MAX_WORK`].
pub fn improvement_p(strata: &[(&[f64], &[f64])]) -> Option<f64> {
    if strata.is_empty() || strata.iter().any(|(x, y)| x.is_empty() || y.is_empty() || x.iter().chain(y.iter()).any(|v| v.is_nan())) {
        return None;
    }
    // A stratum's 2·U·L/(m·n) − L, L the least common multiple of the m·n: P − ½ in units of 1/(2L).
    let l = strata.iter().try_fold(1u64, |l, (x, y)| lcm(l, (x.len() * y.len()) as u64))?;
    let mut constant: i128 = 0;
    let mut parts = Vec::new();
    for (x, y) in strata {
        let pooled: Vec<f64> = x.iter().chain(y.iter()).copied().collect();
        let mid2 = midranks2(&pooled);
        let (m, n) = (x.len() as i64, y.len() as i64);
        let factor = i64::try_from(l / (m * n) as u64).ok()?;
        // 2U = (X's sum of 2·midrank) − m(m + 1).
        constant += factor as i128 * (m * (m + 1)) as i128 + l as i128;
        let observed = mid2[..x.len()].iter().sum();
        parts.push(Part { values: mid2, labelled: x.len(), observed, factor });
    }
    two_sided(&parts, constant)
}

/// The exact two-sided permutation p-value of "the mean over strata of mean(B) − mean(A) is 0", the
/// labels permuted within each stratum, for values that are counts over one denominator
/// ([`counts`]); None where they are not, a stratum is empty on a side, or past [`MAX_WORK`].
pub fn difference_p(strata: &[(&[f64], &[f64])]) -> Option<f64> {
    if strata.is_empty() || strata.iter().any(|(a, b)| a.is_empty() || b.is_empty()) {
        return None;
    }
    let groups: Vec<&[f64]> = strata.iter().flat_map(|&(a, b)| [a, b]).collect();
    let (whole, _) = counts(&groups)?;
    // mean B − mean A = (S_B·(m + n) − K·n)/(m·n) with S_B the B runs' sum, K the stratum's, m = |A|,
    // n = |B|; times L (the least common multiple of the m·n) a whole number.
    let l = strata.iter().try_fold(1u64, |l, (a, b)| lcm(l, (a.len() * b.len()) as u64))?;
    let mut constant: i128 = 0;
    let mut parts = Vec::new();
    for (k, (a, b)) in strata.iter().enumerate() {
        let (va, vb) = (&whole[2 * k], &whole[2 * k + 1]);
        let (m, n) = (a.len() as i64, b.len() as i64);
        let scale = i64::try_from(l / (m * n) as u64).ok()?;
        let total: i64 = va.iter().chain(vb.iter()).sum();
        constant += scale as i128 * (total as i128) * n as i128;
        let values: Vec<i64> = vb.iter().chain(va.iter()).copied().collect();
        parts.push(Part { values, labelled: vb.len(), observed: vb.iter().sum(), factor: scale * (m + n) });
    }
    two_sided(&parts, constant)
}

/// The exact two-sided p-value of the paired permutation (sign-flip) test: in every block (one seed
/// of one state, run in both cells) the two runs' labels are swapped or not, each with probability ½,
/// and the statistic is |mean over strata of the mean paired difference X − Y|. `strata` holds per
/// stratum its blocks (x, y); the values must be counts over one denominator ([`counts`]). None where
/// they are not, a stratum has no block, or past [`MAX_WORK`].
pub fn paired_p(strata: &[Vec<(f64, f64)>]) -> Option<f64> {
    if strata.is_empty() || strata.iter().any(|s| s.is_empty()) {
        return None;
    }
    let flat: Vec<f64> = strata.iter().flat_map(|s| s.iter().flat_map(|&(x, y)| [x, y])).collect();
    let (whole, _) = counts(&[&flat])?;
    let whole = &whole[0];
    let l = strata.iter().try_fold(1u64, |l, s| lcm(l, s.len() as u64))?;
    // A block labelled as run: S = x (its X value); swapped: S = y. X − Y = 2S − (x + y).
    let (mut constant, mut parts, mut k) = (0i128, Vec::new(), 0);
    for s in strata {
        let scale = i64::try_from(l / s.len() as u64).ok()?;
        for _ in s {
            let (x, y) = (whole[k], whole[k + 1]);
            k += 2;
            constant += scale as i128 * (x + y) as i128;
            parts.push(Part { values: vec![x, y], labelled: 1, observed: x, factor: 2 * scale });
        }
    }
    two_sided(&parts, constant)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every relabelling listed: the p-value by brute force, for statistic(split) ≥ observed.
    fn brute(strata: &[(&[f64], &[f64])], statistic: &dyn Fn(&[(Vec<f64>, Vec<f64>)]) -> f64) -> f64 {
        let splits: Vec<Vec<(Vec<f64>, Vec<f64>)>> = strata
            .iter()
            .map(|(a, b)| {
                let pooled: Vec<f64> = a.iter().chain(b.iter()).copied().collect();
                let n = pooled.len();
                (0u32..1 << n)
                    .filter(|mask| mask.count_ones() as usize == a.len())
                    .map(|mask| {
                        let pick = |inside: bool| (0..n).filter(|i| (mask >> i & 1 == 1) == inside).map(|i| pooled[i]).collect();
                        (pick(true), pick(false))
                    })
                    .collect()
            })
            .collect();
        let observed: Vec<(Vec<f64>, Vec<f64>)> = strata.iter().map(|(a, b)| (a.to_vec(), b.to_vec())).collect();
        let threshold = statistic(&observed) - 1e-12;
        let (mut extreme, mut total) = (0u64, 0u64);
        let mut index = vec![0usize; splits.len()];
        loop {
            let split: Vec<(Vec<f64>, Vec<f64>)> = index.iter().zip(&splits).map(|(&i, s)| s[i].clone()).collect();
            total += 1;
            if statistic(&split) >= threshold {
                extreme += 1;
            }
            let mut k = 0;
            while k < index.len() {
                index[k] += 1;
                if index[k] < splits[k].len() {
                    break;
                }
                index[k] = 0;
                k += 1;
            }
            if k == index.len() {
                break;
            }
        }
        extreme as f64 / total as f64
    }

    fn improvement_statistic(split: &[(Vec<f64>, Vec<f64>)]) -> f64 {
        let total: f64 = split
            .iter()
            .map(|(x, y)| {
                let wins: f64 = x.iter().flat_map(|a| y.iter().map(move |b| if a > b { 1.0 } else if a == b { 0.5 } else { 0.0 })).sum();
                wins / (x.len() * y.len()) as f64
            })
            .sum();
        (total / split.len() as f64 - 0.5).abs()
    }

    fn difference_statistic(split: &[(Vec<f64>, Vec<f64>)]) -> f64 {
        let total: f64 = split.iter().map(|(a, b)| b.iter().sum::<f64>() / b.len() as f64 - a.iter().sum::<f64>() / a.len() as f64).sum();
        (total / split.len() as f64).abs()
    }

    #[test]
    fn fractions_are_found_and_reals_are_not() {
        assert_eq!(fraction(1248.0 / 5280.0, MAX_DENOMINATOR), Some((13, 55)));
        assert_eq!(fraction(-7999.0 / 8000.0, MAX_DENOMINATOR), Some((-7999, 8000)));
        assert_eq!(fraction(0.0, MAX_DENOMINATOR), Some((0, 1)));
        assert_eq!(fraction(1.0, MAX_DENOMINATOR), Some((1, 1)));
        assert_eq!(fraction(std::f64::consts::PI, 1000), None);
        assert_eq!(fraction(f64::NAN, 1000), None);
        // A rate summed in another order is the same count, divided once: the same bits.
        let rates: Vec<f64> = (0..33).map(|i| ((i * 37) % 161) as f64 / 160.0).collect();
        let mut reversed = rates.clone();
        reversed.reverse();
        assert_eq!(mean_of_counts(&rates).unwrap().to_bits(), mean_of_counts(&reversed).unwrap().to_bits());
        let (whole, d) = counts(&[&[0.25, 0.5], &[1.0 / 3.0]]).unwrap();
        assert_eq!((whole, d), (vec![vec![3, 6], vec![4]], 12));
        // A value given to six decimals is that fraction, not a nearby one with a smaller denominator.
        assert_eq!(as_fraction(0.742891).to_bits(), 0.742891f64.to_bits());
        assert_eq!(fraction(0.742891, MAX_DENOMINATOR), Some((742_891, 1_000_000)));
        // A real that is no fraction of a small denominator is left as it is.
        for v in [std::f64::consts::PI / 4.0, 0.1 + 1e-7, 1.0 / 3.0 + 1e-12] {
            assert_eq!(as_fraction(v).to_bits(), v.to_bits(), "{v}");
        }
    }

    #[test]
    fn improvement_p_is_the_enumerated_p() {
        let cases: Vec<Vec<(Vec<f64>, Vec<f64>)>> = vec![
            vec![(vec![0.9, 0.8, 0.95], vec![0.1, 0.2, 0.3])],
            vec![(vec![0.9, 0.8, 0.95], vec![0.1, 0.2, 0.3]), (vec![0.5, 0.5], vec![0.5, 0.4, 0.6]), (vec![1.0, 1.0, 1.0], vec![1.0, 0.9, 1.0])],
            vec![(vec![0.3, 0.2], vec![0.1]), (vec![0.4], vec![0.41, 0.39]), (vec![0.7, 0.1, 0.2, 0.3], vec![0.0, 0.05])],
            vec![(vec![1.0, 1.0], vec![1.0, 1.0])],
        ];
        for case in cases {
            let strata: Vec<(&[f64], &[f64])> = case.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
            let exact = improvement_p(&strata).unwrap();
            let expected = brute(&strata, &improvement_statistic);
            assert!((exact - expected).abs() < 1e-12, "{case:?}: {exact} vs {expected}");
        }
    }

    #[test]
    fn difference_p_is_the_enumerated_p_on_counts() {
        let e = |k: &[u32]| k.iter().map(|&k| k as f64 / 160.0).collect::<Vec<f64>>();
        let cases: Vec<Vec<(Vec<f64>, Vec<f64>)>> = vec![
            vec![(e(&[10, 20, 30]), e(&[150, 140, 160]))],
            vec![(e(&[10, 20, 30]), e(&[150, 140, 160])), (e(&[80, 80]), e(&[81, 79, 80])), (e(&[1]), e(&[2, 3]))],
            vec![(e(&[5, 5, 5]), e(&[5, 5, 5]))],
            vec![(vec![0.25, 0.5, 1.0 / 3.0], vec![0.75, 2.0 / 3.0]), (vec![-0.999875, -0.5], vec![-0.25, -0.125])],
        ];
        for case in cases {
            let strata: Vec<(&[f64], &[f64])> = case.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
            let exact = difference_p(&strata).unwrap();
            let expected = brute(&strata, &difference_statistic);
            assert!((exact - expected).abs() < 1e-12, "{case:?}: {exact} vs {expected}");
        }
        assert!(difference_p(&[(&[std::f64::consts::PI, 1.0], &[std::f64::consts::E, 2.0])]).is_none(), "reals are not counts");
    }

    #[test]
    fn paired_p_is_the_enumerated_sign_flip_p() {
        // Two strata: 3 blocks and 2; every sign pattern listed.
        let strata = vec![vec![(10.0 / 160.0, 4.0 / 160.0), (7.0 / 160.0, 7.0 / 160.0), (9.0 / 160.0, 1.0 / 160.0)], vec![(3.0 / 160.0, 5.0 / 160.0), (8.0 / 160.0, 2.0 / 160.0)]];
        let statistic = |signs: &[f64]| {
            let mut k = 0;
            let total: f64 = strata
                .iter()
                .map(|s| {
                    let sum: f64 = s.iter().map(|(x, y)| { let d = signs[k] * (x - y); k += 1; d }).sum();
                    sum / s.len() as f64
                })
                .sum();
            (total / strata.len() as f64).abs()
        };
        let observed = statistic(&[1.0; 5]);
        let extreme = (0u32..32).filter(|mask| statistic(&(0..5).map(|i| if mask >> i & 1 == 1 { -1.0 } else { 1.0 }).collect::<Vec<_>>()) >= observed - 1e-12).count();
        let p = paired_p(&strata).unwrap();
        assert!((p - extreme as f64 / 32.0).abs() < 1e-12, "{p} vs {extreme}/32");
        // Every block favouring X: only the two all-equal-sign patterns are as extreme.
        let all = vec![vec![(0.5, 0.25); 6]];
        assert!((paired_p(&all).unwrap() - 2.0 / 64.0).abs() < 1e-12);
        assert_eq!(paired_p(&[vec![(std::f64::consts::PI, 1.0)]]), None, "reals are not counts");
    }

    #[test]
    fn exact_p_reaches_below_any_monte_carlo_floor() {
        // Six strata of 5 runs against 5, every B run above every A run: p = 2/252^6.
        let a: Vec<f64> = (0..5).map(|k| k as f64 / 160.0).collect();
        let b: Vec<f64> = (10..15).map(|k| k as f64 / 160.0).collect();
        let strata: Vec<(&[f64], &[f64])> = (0..6).map(|_| (a.as_slice(), b.as_slice())).collect();
        let expected = 2.0 / 252f64.powi(6);
        for p in [improvement_p(&strata).unwrap(), difference_p(&strata).unwrap()] {
            assert!((p / expected - 1.0).abs() < 1e-9, "{p} vs {expected}");
        }
    }

    #[test]
    fn past_the_work_bound_it_says_none() {
        let a: Vec<f64> = (0..400).map(|k| (k * 7919 % 100_003) as f64 / 100_003.0).collect();
        let b: Vec<f64> = (0..400).map(|k| (k * 104_729 % 100_003) as f64 / 100_003.0).collect();
        assert!(difference_p(&[(&a, &b)]).is_none());
    }
}
