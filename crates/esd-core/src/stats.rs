//! Paired statistics over clips for the A/B comparison (docs/design.md#metrics): a percentile
//! bootstrap of the frame-weighted mean delta that resamples whole clips, and the Wilcoxon
//! signed-rank test of the clips' mean deltas (scipy's `zero_method="wilcox"`, exact or normal
//! approximation as scipy's `method="auto"` chooses).

use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::metrics::percentile;

/// One clip's deltas: their sum and how many frames they are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipDeltas {
    pub sum: f64,
    pub frames: usize,
}

impl ClipDeltas {
    pub fn mean(&self) -> f64 {
        self.sum / self.frames as f64
    }
}

/// How the bootstrap resamples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BootstrapOptions {
    /// Resamples drawn.
    pub resamples: usize,
    /// The seed of the resampling (the same seed, the same interval).
    pub seed: u64,
    /// The interval's coverage (0.95: the 2.5th to the 97.5th percentile).
    pub level: f64,
}

impl Default for BootstrapOptions {
    fn default() -> Self {
        BootstrapOptions {
            resamples: 10_000,
            seed: 0,
            level: 0.95,
        }
    }
}

/// A confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub low: f64,
    pub high: f64,
}

impl Interval {
    /// Whether the interval lies wholly above (`> 0`) or below (`< 0`) zero.
    pub fn excludes_zero(&self) -> bool {
        self.low > 0.0 || self.high < 0.0
    }
}

/// The clips each resample draws (with replacement, `n` of `n`), resample by resample: the
/// indices the interval is computed from, public so that a reference implementation can be fed
/// the same draws.
pub fn resample_indices(n: usize, options: &BootstrapOptions) -> Vec<Vec<usize>> {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    (0..options.resamples)
        .map(|_| (0..n).map(|_| rng.random_range(0..n)).collect())
        .collect()
}

/// The frame-weighted mean delta of each resample of `clips` (a clip's frames stay together).
pub fn bootstrap_means(clips: &[ClipDeltas], options: &BootstrapOptions) -> Vec<f64> {
    resample_indices(clips.len(), options)
        .into_iter()
        .map(|draw| {
            let (sum, frames) = draw.iter().fold((0.0, 0usize), |(s, n), &i| {
                (s + clips[i].sum, n + clips[i].frames)
            });
            sum / frames as f64
        })
        .collect()
}

/// The percentile interval of the bootstrap of `clips`' frame-weighted mean delta; `None`
/// without a clip with frames.
pub fn bootstrap_interval(clips: &[ClipDeltas], options: &BootstrapOptions) -> Option<Interval> {
    let clips: Vec<ClipDeltas> = clips.iter().copied().filter(|c| c.frames > 0).collect();
    if clips.is_empty() {
        return None;
    }
    let mut means = bootstrap_means(&clips, options);
    means.sort_by(f64::total_cmp);
    let tail = (1.0 - options.level) / 2.0;
    Some(Interval {
        low: percentile(&means, tail)?,
        high: percentile(&means, 1.0 - tail)?,
    })
}

/// How a Wilcoxon p-value was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WilcoxonMethod {
    /// From the exact distribution of the signed-rank sum (no ties, at most
    /// [`EXACT_UP_TO`] non-zero differences).
    Exact,
    /// The normal approximation with the tie correction, no continuity correction.
    Approx,
}

/// The largest number of non-zero differences for the exact distribution (scipy's choice).
pub const EXACT_UP_TO: usize = 50;

/// A two-sided Wilcoxon signed-rank test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wilcoxon {
    /// `min(r+, r-)`, scipy's statistic of the two-sided test.
    pub statistic: f64,
    pub p_value: f64,
    /// Non-zero differences ranked (zeros are dropped: `zero_method="wilcox"`).
    pub n: usize,
    pub method: WilcoxonMethod,
}

/// The average ranks (1-based) of `v` (ties share the mean of their ranks) and, per group of
/// ties, its size.
fn average_ranks(v: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut ranks = vec![0.0; v.len()];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && v[order[j + 1]] == v[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            ranks[k] = rank;
        }
        ties.push(j - i + 1);
        i = j + 1;
    }
    (ranks, ties)
}

/// P(W+ <= k) under the null for `n` differences without ties: subsets of 1..=n by rank sum.
fn exact_cdf(n: usize, k: usize) -> f64 {
    let max = n * (n + 1) / 2;
    let mut counts = vec![0.0f64; max + 1];
    counts[0] = 1.0;
    for r in 1..=n {
        for s in (r..=max).rev() {
            counts[s] += counts[s - r];
        }
    }
    let total = 2f64.powi(n as i32);
    counts[..=k.min(max)].iter().sum::<f64>() / total
}

/// The two-sided Wilcoxon signed-rank test of the differences `d` (their median 0 under the
/// null); `None` when no difference is non-zero and finite.
pub fn wilcoxon(d: &[f64]) -> Option<Wilcoxon> {
    let d: Vec<f64> = d
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x != 0.0)
        .collect();
    let n = d.len();
    if n == 0 {
        return None;
    }
    let abs: Vec<f64> = d.iter().map(|x| x.abs()).collect();
    let (ranks, ties) = average_ranks(&abs);
    let r_plus: f64 = d
        .iter()
        .zip(&ranks)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total = (n * (n + 1)) as f64 / 2.0;
    let statistic = r_plus.min(total - r_plus);
    let has_ties = ties.iter().any(|&t| t > 1);
    let (p_value, method) = if !has_ties && n <= EXACT_UP_TO {
        // without ties the ranks are 1..=n and the statistic an integer
        let p = 2.0 * exact_cdf(n, statistic as usize);
        (p.min(1.0), WilcoxonMethod::Exact)
    } else {
        let n = n as f64;
        let tie_term: f64 = ties
            .iter()
            .map(|&t| {
                let t = t as f64;
                t * (t * t - 1.0)
            })
            .sum();
        let var = (n * (n + 1.0) * (2.0 * n + 1.0) - 0.5 * tie_term) / 24.0;
        let z = (r_plus - n * (n + 1.0) / 4.0) / var.sqrt();
        // 2 · P(Z > |z|) = erfc(|z| / √2)
        let p = if var > 0.0 {
            libm::erfc(z.abs() / std::f64::consts::SQRT_2)
        } else {
            1.0
        };
        (p.min(1.0), WilcoxonMethod::Approx)
    };
    Some(Wilcoxon {
        statistic,
        p_value,
        n,
        method,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_p_values_match_the_tables() {
        // Catches: a wrong null distribution. n = 5 with all differences positive: the smallest
        // two-sided p-value, 2 / 2^5; n = 3: 0.25 (why 3 clips cannot be significant).
        let w = wilcoxon(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!((w.statistic, w.method), (0.0, WilcoxonMethod::Exact));
        assert!((w.p_value - 0.0625).abs() < 1e-12, "{w:?}");
        assert!((wilcoxon(&[0.1, 0.2, 0.3]).unwrap().p_value - 0.25).abs() < 1e-12);
        // symmetric: the p-value of -d is that of d
        let a = wilcoxon(&[1.0, -2.0, 3.0, 4.0, -5.5, 6.0]).unwrap();
        let b = wilcoxon(&[-1.0, 2.0, -3.0, -4.0, 5.5, -6.0]).unwrap();
        assert_eq!(a.p_value, b.p_value);
        assert!(wilcoxon(&[0.0, 0.0]).is_none());
    }

    #[test]
    fn identical_clips_give_a_zero_interval() {
        // Catches: an interval that is not [0, 0] when every delta is 0 (a tie counted as a
        // difference).
        let clips = [ClipDeltas {
            sum: 0.0,
            frames: 3,
        }; 4];
        let i = bootstrap_interval(&clips, &BootstrapOptions::default()).unwrap();
        assert_eq!((i.low, i.high), (0.0, 0.0));
        assert!(!i.excludes_zero());
    }
}
