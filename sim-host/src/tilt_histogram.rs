//! The pointing report's sample statistics: every beam's tilt over every
//! sample of a run, kept as a histogram so that runs and shards merge by
//! adding counts, and its 99.9th percentile read from the merged counts.
//!
//! Method: bins of [`TILT_BIN_NRAD`] (0.01 nrad) from 0, sparse (only the
//! bins a sample fell in), no upper end. The percentile `p` of `n`
//! samples is the nearest-rank order statistic, the `ceil(p n)`-th
//! smallest; the histogram gives the upper edge of the bin that sample is
//! in, capped at the worst tilt: never below the exact order statistic and
//! at most one bin (0.01 nrad) above it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Bins per nrad.
pub const BINS_PER_NRAD: f64 = 100.0;
/// Width of a bin, nrad: the percentile's resolution.
pub const TILT_BIN_NRAD: f64 = 1.0 / BINS_PER_NRAD;

/// The percentile the report gives.
pub const TILT_PERCENTILE: f64 = 0.999;

/// One beam's tilts over the samples of one run or more.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltHistogram {
    /// Samples per bin (bin `k` holds `[k, k + 1) * TILT_BIN_NRAD`), the
    /// empty bins left out.
    pub counts: BTreeMap<u32, u64>,
}

impl TiltHistogram {
    /// Count one sample of `tilt_nrad` (a non-finite or negative tilt
    /// falls in the last or the first bin: the worst tilt, which is kept
    /// apart, says which).
    pub fn add(&mut self, tilt_nrad: f64) {
        let k = (tilt_nrad * BINS_PER_NRAD).floor();
        // `as` saturates: NaN to 0, beyond u32 to its maximum.
        *self.counts.entry(k as u32).or_insert(0) += 1;
    }

    /// Add the counts of `other`.
    pub fn merge(&mut self, other: &Self) {
        for (k, n) in &other.counts {
            *self.counts.entry(*k).or_insert(0) += n;
        }
    }

    /// Samples counted.
    pub fn samples(&self) -> u64 {
        self.counts.values().sum()
    }

    /// The `p` percentile (nearest rank), nrad, as an upper edge of its bin
    /// capped at `max_nrad` (the worst tilt of the same samples); `None`
    /// with no sample or `p` outside (0, 1].
    pub fn percentile_nrad(&self, p: f64, max_nrad: f64) -> Option<f64> {
        let n = self.samples();
        if n == 0 || !(p > 0.0 && p <= 1.0) {
            return None;
        }
        let rank = ((p * n as f64).ceil() as u64).clamp(1, n);
        let mut seen = 0;
        for (k, c) in &self.counts {
            seen += c;
            if seen >= rank {
                // Divided, not multiplied by the width: 756 / 100 prints
                // as 7.56, 756 * 0.01 as 7.5600000000000005.
                let upper = f64::from(k.saturating_add(1)) / BINS_PER_NRAD;
                return Some(upper.min(max_nrad));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A known set: the percentile against a direct sort.
    #[test]
    fn the_percentile_brackets_the_sorted_order_statistic_within_a_bin() {
        // 10,007 tilts spread over 0-12 nrad, not on the bin grid, some
        // far out (the tail is what the 99.9th percentile reads).
        let tilts: Vec<f64> = (0..10_007u32)
            .map(|i| {
                let u = f64::from((i * 7919) % 10_007) / 10_007.0;
                12.0 * u * u + if i % 997 == 0 { 30.0 } else { 0.0 }
            })
            .collect();
        let mut h = TiltHistogram::default();
        for t in &tilts {
            h.add(*t);
        }
        let mut sorted = tilts.clone();
        sorted.sort_by(f64::total_cmp);
        let max = sorted.last().copied().unwrap_or(0.0);
        for p in [0.5, 0.9, 0.99, TILT_PERCENTILE, 1.0] {
            let rank = (p * sorted.len() as f64).ceil() as usize;
            let exact = sorted[rank - 1];
            let got = h.percentile_nrad(p, max);
            assert!(got.is_some());
            let got = got.unwrap_or(f64::NAN);
            assert!(
                got >= exact && got <= exact + TILT_BIN_NRAD,
                "p {p}: {got} against {exact}"
            );
        }
        assert_eq!(h.percentile_nrad(1.0, max), Some(max));
        assert_eq!(h.samples(), tilts.len() as u64);
    }

    #[test]
    fn no_sample_has_no_percentile_and_merging_adds_counts() {
        let mut a = TiltHistogram::default();
        assert_eq!(a.percentile_nrad(TILT_PERCENTILE, 1.0), None);
        let mut b = TiltHistogram::default();
        a.add(1.0);
        b.add(2.0);
        b.add(1.004);
        a.merge(&b);
        assert_eq!(a.samples(), 3);
        assert_eq!(a.counts.get(&100), Some(&2));
        assert_eq!(a.counts.get(&200), Some(&1));
        assert_eq!(a.percentile_nrad(0.5, 2.0), Some(101.0 * TILT_BIN_NRAD));
    }
}
