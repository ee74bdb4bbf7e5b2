//! What a closed-loop run measures (Section IV), per slot and as averages.
//!
//! * Tracking NMSE = Tr C_e\[n\] / MSE_max and estimation error = |alpha_e - alpha_hat|^2 / MSE_max
//!   (the figures show their log10; docs/design.md §3);
//! * securely served: u_k = 1, actual R_k >= R_min and actual leakage R_e^k <= R_Leakage, both with
//!   the TRUE channels (docs/design.md §3); leakage violations are counted separately, never
//!   hidden;
//! * CCDF of the served count F(m) = #{n : served\[n\] > m} / N (Section IV-B);
//! * average data rate per user: the mean over slots and users of R_k counted when securely
//!   served (scaled by delta_Com / delta for SCSS).

use serde::{Deserialize, Serialize};

/// Measurements of one slot.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct SlotMetrics {
    /// Slot n (1-based).
    pub n: usize,
    /// I-UAV position q_b\[n\].
    pub q_b: [f64; 3],
    /// True E-UAV position.
    pub q_e: [f64; 3],
    /// Estimated E-UAV position (posterior).
    pub q_e_hat: [f64; 3],
    /// Tr C_e\[n\] / MSE_max.
    pub nmse_lin: f64,
    /// |alpha_e - alpha_hat|^2 / MSE_max.
    pub est_err_lin: f64,
    /// Users scheduled (u_k = 1).
    pub scheduled: usize,
    /// Users securely served (judged with the true channels).
    pub served: usize,
    /// Sum over securely served users of their rate (bit/s/Hz), SCSS-scaled.
    pub rate_sum: f64,
    /// Scheduled users whose true leakage exceeds R_Leakage.
    pub leakage_violations: usize,
    /// Scheduled users whose true rate falls short of R_min.
    pub rate_shortfalls: usize,
    /// The strict navigation problem was feasible.
    pub nav_feasible: bool,
    /// sigma_h^2 used by the allocation (W, channel units); None when the slot had none.
    pub sigma_h2: Option<f64>,
    /// The core returned an error in this slot (it became predict-only / jam-only).
    pub error: Option<String>,
    /// Allocation solve time (us).
    pub alloc_us: f64,
    /// Whether the bound covered the true prediction error, |h_be - h_be_pred|^2 <= sigma_h^2
    /// (None for schemes without a prediction or when not recorded). A leakage violation in a
    /// covered slot is an allocator defect; an uncovered one is the bound's outage.
    #[serde(default)]
    pub bound_covered: Option<bool>,
    /// The true squared prediction error |h_be - h_be_pred|^2 the coverage is judged on (W,
    /// channel units; recorded where `bound_covered` is).
    #[serde(default)]
    pub wiretap_error2: Option<f64>,
    /// Position NEES of the prediction against the truth, e^T C_pos\[n|n-1\]^{-1} e (None for
    /// schemes without a tracker; [`crate::sim::consistency`]).
    #[serde(default)]
    pub nees_pos: Option<f64>,
    /// Slots since the E-UAV's latest turn of its route (0 in the turn's slot; None before the
    /// first; [`crate::sim::consistency::since_turn`]).
    #[serde(default)]
    pub since_turn: Option<usize>,
}

/// Averages of one run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunSummary {
    /// Mean Tr C_e / MSE_max.
    pub mean_nmse_lin: f64,
    /// Mean log10(Tr C_e / MSE_max) over the slots with C_e != 0 (None if there are none: GS).
    pub mean_nmse_log10: Option<f64>,
    /// Mean |alpha_e - alpha_hat|^2 / MSE_max.
    pub mean_est_err_lin: f64,
    /// Mean position error over slots 20..=N (m).
    pub mean_pos_err_m: f64,
    /// Average data rate per user (bit/s/Hz).
    pub avg_rate: f64,
    /// Mean number of securely served users.
    pub mean_served: f64,
    /// CCDF F(m), m = 0..K-1.
    pub ccdf: Vec<f64>,
    /// Total leakage violations.
    pub leakage_violations: usize,
    /// Slots whose strict navigation problem was infeasible.
    pub invalid_nav_slots: Vec<usize>,
    /// Slots with a core error.
    pub errors: usize,
    /// Median allocation time (us).
    pub alloc_us_median: f64,
    /// Scheduled user-slots (sum over slots of the users scheduled): the trials of the leakage
    /// rate.
    #[serde(default)]
    pub scheduled_user_slots: usize,
    /// Securely served user-slots.
    #[serde(default)]
    pub served_user_slots: usize,
    /// Sum over slots of the securely served users' rates (bit/s/Hz, SCSS-scaled).
    #[serde(default)]
    pub rate_total: f64,
    /// Leakage violations in slots whose bound covered the true prediction error (must be 0);
    /// None when no slot recorded its coverage.
    #[serde(default)]
    pub leakage_violations_covered: Option<usize>,
    /// Slots whose bound coverage was recorded, and how many of them were covered.
    #[serde(default)]
    pub coverage_slots: (usize, usize),
}

impl RunSummary {
    /// The average rate per *served* user-slot (bit/s/Hz; NaN when nobody was served): the
    /// second reading of the paper's "average data rate" (claim 9). At least R_min for every
    /// scheme but SCSS, whose rates are scaled by delta_Com.
    pub fn rate_per_served(&self) -> f64 {
        if self.served_user_slots == 0 {
            f64::NAN
        } else {
            self.rate_total / self.served_user_slots as f64
        }
    }
}

/// Median of `v` (NaN when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Summarises the slots of a run with `users` GUs.
pub fn summarize(slots: &[SlotMetrics], users: usize) -> RunSummary {
    let n = slots.len().max(1) as f64;
    let mean = |f: &dyn Fn(&SlotMetrics) -> f64| slots.iter().map(f).sum::<f64>() / n;
    let late: Vec<f64> = slots
        .iter()
        .filter(|s| s.n >= 20)
        .map(SlotMetrics::position_error)
        .collect();
    let logs: Vec<f64> = slots
        .iter()
        .filter(|s| s.nmse_lin > 0.0)
        .map(|s| s.nmse_lin.log10())
        .collect();
    RunSummary {
        mean_nmse_lin: mean(&|s| s.nmse_lin),
        mean_nmse_log10: (!logs.is_empty()).then(|| logs.iter().sum::<f64>() / logs.len() as f64),
        mean_est_err_lin: mean(&|s| s.est_err_lin),
        mean_pos_err_m: late.iter().sum::<f64>() / late.len().max(1) as f64,
        avg_rate: mean(&|s| s.rate_sum) / users.max(1) as f64,
        mean_served: mean(&|s| s.served as f64),
        ccdf: (0..users)
            .map(|m| slots.iter().filter(|s| s.served > m).count() as f64 / n)
            .collect(),
        leakage_violations: slots.iter().map(|s| s.leakage_violations).sum(),
        invalid_nav_slots: slots
            .iter()
            .filter(|s| !s.nav_feasible)
            .map(|s| s.n)
            .collect(),
        errors: slots.iter().filter(|s| s.error.is_some()).count(),
        alloc_us_median: median(slots.iter().map(|s| s.alloc_us).collect()),
        scheduled_user_slots: slots.iter().map(|s| s.scheduled).sum(),
        served_user_slots: slots.iter().map(|s| s.served).sum(),
        rate_total: slots.iter().map(|s| s.rate_sum).sum(),
        leakage_violations_covered: slots.iter().any(|s| s.bound_covered.is_some()).then(|| {
            slots
                .iter()
                .filter(|s| s.bound_covered == Some(true))
                .map(|s| s.leakage_violations)
                .sum()
        }),
        coverage_slots: (
            slots.iter().filter(|s| s.bound_covered.is_some()).count(),
            slots
                .iter()
                .filter(|s| s.bound_covered == Some(true))
                .count(),
        ),
    }
}

/// Columns of a per-slot CSV of one run ([`slot_rows`]): `isnc run --csv`, reproduce's
/// `series/<run>.seeds.csv` (docs/outputs.md).
pub const SLOT_COLUMNS: &str = "seed,n,qb_x,qb_y,qb_z,qe_x,qe_y,qe_z,qe_hat_x,qe_hat_y,qe_hat_z,\
pos_err_m,nmse_lin,est_err_lin,scheduled,served,rate_sum,leakage_violations,rate_shortfalls,\
nav_feasible,sigma_h2,bound_covered,nees_pos,error";

/// The per-slot rows of a run with world seed `seed`, in [`SLOT_COLUMNS`] order, one line each;
/// every real printed in full (the shortest text that reads back to the same `f64`), so a
/// reader recomputes the run's means exactly. An empty cell is a value the slot does not have.
pub fn slot_rows(out: &mut String, seed: u64, slots: &[SlotMetrics]) {
    use std::fmt::Write as _;
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:e}"));
    for m in slots {
        let _ = write!(out, "{seed},{}", m.n);
        for v in m.q_b.iter().chain(&m.q_e).chain(&m.q_e_hat) {
            let _ = write!(out, ",{v}");
        }
        let _ = writeln!(
            out,
            ",{},{:e},{:e},{},{},{},{},{},{},{},{},{},{}",
            m.position_error(),
            m.nmse_lin,
            m.est_err_lin,
            m.scheduled,
            m.served,
            m.rate_sum,
            m.leakage_violations,
            m.rate_shortfalls,
            u8::from(m.nav_feasible),
            opt(m.sigma_h2),
            m.bound_covered
                .map_or(String::new(), |b| u8::from(b).to_string()),
            opt(m.nees_pos),
            m.error
                .as_deref()
                .map_or(String::new(), |e| e.replace([',', '\n', '"'], ";"))
        );
    }
}

impl SlotMetrics {
    /// |q_e - q_e_hat| (m): the distance between the true and the estimated E-UAV position.
    pub fn position_error(&self) -> f64 {
        (0..3)
            .map(|i| (self.q_e[i] - self.q_e_hat[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slot(n: usize, served: usize, nmse: f64) -> SlotMetrics {
        SlotMetrics {
            n,
            q_b: [0.0; 3],
            q_e: [3.0, 4.0, 0.0],
            q_e_hat: [0.0; 3],
            nmse_lin: nmse,
            est_err_lin: 0.0,
            scheduled: served,
            served,
            rate_sum: 5.0 * served as f64,
            leakage_violations: 0,
            rate_shortfalls: 0,
            nav_feasible: n != 2,
            sigma_h2: Some(0.0),
            error: None,
            alloc_us: n as f64,
            bound_covered: None,
            wiretap_error2: None,
            nees_pos: None,
            since_turn: None,
        }
    }

    #[test]
    fn ccdf_rates_and_invalid_slots() {
        let slots: Vec<_> = (1..=20).map(|n| slot(n, n % 3, 0.1)).collect();
        let s = summarize(&slots, 3);
        // served counts cycle 1, 2, 0: F(0) = P(served > 0) = 14/20, F(1) = 7/20, F(2) = 0
        assert!((s.ccdf[0] - 14.0 / 20.0).abs() < 1e-12);
        assert!((s.ccdf[1] - 7.0 / 20.0).abs() < 1e-12);
        assert_eq!(s.ccdf[2], 0.0);
        assert!((s.avg_rate - 5.0 * (21.0 / 20.0) / 3.0).abs() < 1e-12);
        assert_eq!(s.invalid_nav_slots, vec![2]);
        assert!((s.mean_pos_err_m - 5.0).abs() < 1e-12);
        assert!((s.mean_nmse_log10.unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(median(vec![3.0, 1.0, 2.0, 10.0]), 2.5);
        assert_eq!(s.scheduled_user_slots, 21);
        assert_eq!(s.served_user_slots, 21);
        assert!((s.rate_per_served() - 5.0).abs() < 1e-12);
        assert_eq!(s.leakage_violations_covered, None);
    }

    #[test]
    fn violations_where_the_bound_covered_are_counted_apart() {
        let mut slots: Vec<_> = (1..=4).map(|n| slot(n, 1, 0.1)).collect();
        slots[0].leakage_violations = 2;
        slots[0].bound_covered = Some(false);
        slots[1].leakage_violations = 1;
        slots[1].bound_covered = Some(true);
        slots[2].bound_covered = Some(true);
        let s = summarize(&slots, 3);
        assert_eq!(s.leakage_violations, 3);
        assert_eq!(s.leakage_violations_covered, Some(1));
        assert_eq!(s.coverage_slots, (3, 2));
    }
}
