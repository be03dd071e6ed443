//! The workspace's one statistics helper: percentiles and a distribution summary.
//!
//! One rank rule: the percentile `q` (a fraction in `[0, 1]`) of `n` values is the value of
//! rank `round((n − 1) · q)` in ascending order (rank 0 the smallest; `q = 0.5` of an even count
//! is the upper of the two middle values, `q = 1` the largest). No interpolation: the result is
//! always one of the values.
//!
//! One rule for empty input: there is no percentile of nothing, so the functions return `None`
//! (never a silent `0.0` or NaN). A `q` outside `[0, 1]` is clamped to it; a NaN `q` gives
//! `None`. Values are ordered by [`f64::total_cmp`] (a NaN value sorts after +∞).

use serde::{Deserialize, Serialize};

/// The rank of percentile `q` among `n ≥ 1` values, or None for a NaN `q`.
fn rank(n: usize, q: f64) -> Option<usize> {
    if q.is_nan() {
        return None;
    }
    let k = ((n - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    Some(k.min(n - 1))
}

/// Percentile `q` of values already sorted in ascending order; `None` when empty.
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    rank(sorted.len(), q).map(|k| sorted[k])
}

/// Percentile `q` of unsorted values, found by selection (`v` is reordered, not sorted): the
/// same value [`percentile`] gives on the sorted values. `None` when empty.
pub fn percentile_unsorted(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let k = rank(v.len(), q)?;
    let (_, x, _) = v.select_nth_unstable_by(k, f64::total_cmp);
    Some(*x)
}

/// A distribution summary: count, median, 90th and 99th percentiles, mean and extremes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Smallest.
    pub min: f64,
    /// Median (percentile 0.5).
    pub p50: f64,
    /// Percentile 0.9.
    pub p90: f64,
    /// Percentile 0.99.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Arithmetic mean.
    pub mean: f64,
}

impl Summary {
    /// The summary of `values` (in any order); `None` when empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        let mut s = values.to_vec();
        s.sort_by(f64::total_cmp);
        Self::of_sorted(&s)
    }

    /// The summary of values already sorted in ascending order; `None` when empty.
    pub fn of_sorted(sorted: &[f64]) -> Option<Self> {
        let (&min, &max) = (sorted.first()?, sorted.last()?);
        Some(Self {
            n: sorted.len(),
            min,
            p50: percentile(sorted, 0.5)?,
            p90: percentile(sorted, 0.9)?,
            p99: percentile(sorted, 0.99)?,
            max,
            mean: sorted.iter().sum::<f64>() / sorted.len() as f64,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_input_has_no_percentile() {
        assert_eq!(percentile(&[], 0.5), None);
        assert_eq!(percentile_unsorted(&mut [], 0.5), None);
        assert_eq!(Summary::of(&[]), None);
        assert_eq!(percentile(&[1.0], f64::NAN), None);
    }

    #[test]
    fn rank_is_round_of_n_minus_one_times_q() {
        let v: Vec<f64> = (0..10).map(f64::from).collect(); // 0..=9
        assert_eq!(percentile(&v, 0.0), Some(0.0));
        assert_eq!(percentile(&v, 0.5), Some(5.0)); // round(4.5) = 5 (upper middle)
        assert_eq!(percentile(&v, 0.9), Some(8.0)); // round(8.1) = 8
        assert_eq!(percentile(&v, 0.99), Some(9.0)); // round(8.91) = 9
        assert_eq!(percentile(&v, 1.0), Some(9.0));
        assert_eq!(percentile(&[7.0], 0.99), Some(7.0));
        // out of range: clamped
        assert_eq!(percentile(&v, 2.0), Some(9.0));
        assert_eq!(percentile(&v, -1.0), Some(0.0));
    }

    #[test]
    fn selection_agrees_with_sorting() {
        let mut x = 0.3_f64;
        let v: Vec<f64> = (0..101)
            .map(|_| {
                x = (x * 3.7).fract() * 10.0 - 5.0;
                x
            })
            .collect();
        let mut s = v.clone();
        s.sort_by(f64::total_cmp);
        for q in [0.0, 0.1, 0.25, 0.5, 0.9, 0.99, 1.0] {
            let mut w = v.clone();
            assert_eq!(percentile_unsorted(&mut w, q), percentile(&s, q), "q {q}");
        }
    }

    #[test]
    fn summary_of_a_small_set() {
        let s = Summary::of(&[3.0, 1.0, 2.0, 4.0]).expect("summary");
        assert_eq!(s.n, 4);
        assert_eq!((s.min, s.max), (1.0, 4.0));
        assert_eq!(s.p50, 3.0); // round(1.5) = 2 → the third value
        assert_eq!(s.p99, 4.0);
        assert_eq!(s.mean, 2.5);
    }
}
