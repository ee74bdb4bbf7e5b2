//! The bound's size against the actual error in closed-loop runs (`isnc reproduce`'s
//! `bound_over_error`, docs/design.md §3 "The leakage violations", (2)).

use crate::paper::runs::RunResult;
use crate::sim::metrics::SlotMetrics;
use isnc_core::bound::{Margin, MARGIN_EDGES_M};
use nalgebra::Vector3;

/// The bound's size against the actual error over a set of slots: the geometric mean of
/// sigma_h^2 / |h_be - h^_be|^2 over the slots that recorded both (and an error > 0), with
/// the count, overall and per distance band of the true E-UAV distance (the margin's bands,
/// `isnc_core::bound::MARGIN_EDGES_M`); and the slots whose bound covered the true error, of
/// those recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundSize {
    /// (geometric mean, slots) over all slots.
    pub all: (f64, usize),
    /// (geometric mean, slots) per distance band, nearest first.
    pub bands: [(f64, usize); MARGIN_EDGES_M.len() + 1],
    /// (covered, recorded) slots.
    pub covered: (usize, usize),
}

/// The names of the distance bands of [`BoundSize::bands`]: `< 20 m`, `20-50 m`, ...
pub fn band_names() -> Vec<String> {
    let mut names = vec![format!("< {} m", MARGIN_EDGES_M[0])];
    for w in MARGIN_EDGES_M.windows(2) {
        names.push(format!("{}-{} m", w[0], w[1]));
    }
    names.push(format!("> {} m", MARGIN_EDGES_M[MARGIN_EDGES_M.len() - 1]));
    names
}

impl BoundSize {
    /// Of the slots of `runs`.
    pub fn of<'a>(runs: impl IntoIterator<Item = &'a RunResult>) -> Self {
        Self::of_slots(runs.into_iter().flat_map(|r| &r.slots))
    }

    /// Of `slots`.
    pub fn of_slots<'a>(slots: impl IntoIterator<Item = &'a SlotMetrics>) -> Self {
        let mut sum = [(0.0, 0usize); MARGIN_EDGES_M.len() + 1];
        let mut covered = (0, 0);
        for s in slots {
            if let Some(c) = s.bound_covered {
                covered.0 += usize::from(c);
                covered.1 += 1;
            }
            if let (Some(b), Some(e)) = (s.sigma_h2, s.wiretap_error2) {
                if b > 0.0 && e > 0.0 {
                    let d = Vector3::from(s.q_e) - Vector3::from(s.q_b);
                    let band = &mut sum[Margin::band(d.norm())];
                    band.0 += (b / e).ln();
                    band.1 += 1;
                }
            }
        }
        let mean = |(s, n): (f64, usize)| ((s / n.max(1) as f64).exp(), n);
        let total = sum.iter().fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        Self {
            all: mean(total),
            bands: sum.map(mean),
            covered,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slot(d: f64, sigma_h2: f64, error2: Option<f64>) -> SlotMetrics {
        SlotMetrics {
            n: 1,
            q_b: [100.0, 100.0, 60.0],
            q_e: [100.0 + d, 100.0, 60.0],
            q_e_hat: [0.0; 3],
            nmse_lin: 0.0,
            est_err_lin: 0.0,
            scheduled: 1,
            served: 1,
            rate_sum: 5.0,
            leakage_violations: 0,
            rate_shortfalls: 0,
            nav_feasible: true,
            sigma_h2: Some(sigma_h2),
            error: None,
            alloc_us: 0.0,
            bound_covered: error2.map(|e| e <= sigma_h2),
            wiretap_error2: error2,
            ..SlotMetrics::default()
        }
    }

    #[test]
    fn the_bound_size_is_a_geometric_mean_per_distance_band() {
        // Close: ratios 2 and 50 (geometric mean 10); far: 1000; a slot of error 0 and one
        // without a record count for neither the means nor (the latter) the coverage.
        let slots = [
            slot(10.0, 2.0, Some(1.0)),
            slot(15.0, 50.0, Some(1.0)),
            slot(150.0, 1.0, Some(1e-3)),
            slot(150.0, 1.0, Some(0.0)),
            slot(60.0, 1.0, None),
            slot(30.0, 1.0, Some(2.0)),
        ];
        let b = BoundSize::of_slots(&slots);
        assert!(
            (b.bands[0].0 - 10.0).abs() < 1e-9 && b.bands[0].1 == 2,
            "{b:?}"
        );
        assert!(
            (b.bands[3].0 - 1000.0).abs() < 1e-6 && b.bands[3].1 == 1,
            "{b:?}"
        );
        assert_eq!((b.bands[1].1, b.bands[2].1), (1, 0));
        // Over all four: (2 * 50 * 1000 * 0.5)^(1/4) = 50000^(1/4).
        assert!(
            (b.all.0 - 50_000f64.powf(0.25)).abs() < 1e-9 && b.all.1 == 4,
            "{b:?}"
        );
        assert_eq!(b.covered, (4, 5));
    }
}
