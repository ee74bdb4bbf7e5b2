//! The tracker's consistency against the truth (docs/design.md §3, "Process noise and the
//! tracker"): the position NEES of the *predicted* state, e^T C_pos\[n|n-1\]^{-1} e with
//! e = q_e\[n\] - q^_e\[n|n-1\] (3 degrees of freedom, mean 3 for a consistent filter), averaged
//! separately over the slots on the E-UAV's straight legs and over the [`TURN_SLOTS`] slots after
//! each of its turns.
//!
//! The E-UAV turns at the interior waypoints of its [`Route`]: the turn at waypoint k, reached at
//! t_k = s_k / speed (s_k the route length up to it), first shows in slot n_k = floor(t_k /
//! delta) + 1, the first slot whose true velocity is the new leg's (a slot exactly at t_k still
//! has the old one, [`Route::state_at`]). Slot n is "after a turn" when n - n_k < [`TURN_SLOTS`]
//! for the latest n_k <= n; every other slot (before the first turn too) is on a straight leg.
//! The E-UAV's manoeuvre faults (`isnc stress`) are not turns of the route.

use super::metrics::SlotMetrics;
use super::route::Route;
use isnc_core::state::{position, TargetState};
use isnc_core::tracking::Tracker;
use isnc_core::{cast, Real};
use nalgebra::{Matrix3, Vector3};

/// Slots after each turn averaged as the turn's (the first is the turn's own slot).
pub const TURN_SLOTS: usize = 6;

/// The first slot of each turn of `route` flown with slot duration `slot_s` (s), in flight order.
pub fn turn_slots(route: &Route, slot_s: f64) -> Vec<usize> {
    let w = route.waypoints();
    let mut s = 0.0;
    let mut out = Vec::with_capacity(w.len().saturating_sub(2));
    for k in 1..w.len().saturating_sub(1) {
        s += (w[k] - w[k - 1]).norm();
        let t = s / route.speed();
        if t.is_finite() {
            out.push((t / slot_s).floor() as usize + 1);
        }
    }
    out
}

/// Slots since the E-UAV's latest turn in slot `n` (0 in the turn's own slot; None before its
/// first turn).
pub fn since_turn(route: &Route, slot_s: f64, n: usize) -> Option<usize> {
    turn_slots(route, slot_s)
        .into_iter()
        .filter(|&k| k <= n)
        .max()
        .map(|k| n - k)
}

/// e^T C^{-1} e for the position error `e` and covariance `c` (None when `c` is not positive
/// definite).
pub fn nees(c: &Matrix3<f64>, e: &Vector3<f64>) -> Option<f64> {
    c.cholesky().map(|l| e.dot(&l.solve(e)))
}

/// The position NEES of `tracker`'s prediction (it must hold slot n's, after
/// [`Tracker::predict`]) against the true E-UAV state `truth` of the slot.
pub fn position_nees<T: Real>(tracker: &Tracker<T>, truth: &TargetState<f64>) -> Option<f64> {
    let c: Matrix3<f64> = tracker
        .predicted_covariance()
        .fixed_view::<3, 3>(0, 0)
        .map(cast);
    let q: Vector3<f64> = position(tracker.predicted()).map(cast);
    nees(&c, &(position(truth) - q))
}

/// A mean over slots and how many slots it is of.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Mean {
    /// Sum of the values.
    pub sum: f64,
    /// Number of values.
    pub count: usize,
}

impl Mean {
    /// Adds one value.
    pub fn add(&mut self, x: f64) {
        self.sum += x;
        self.count += 1;
    }

    /// The mean (None of no values).
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
}

/// Prediction NEES averaged over straight-leg slots and over the slots after turns.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Consistency {
    /// Slots on straight legs.
    pub straight: Mean,
    /// The [`TURN_SLOTS`] slots after each turn.
    pub turn: Mean,
    /// Of those, the turn's own slot (since_turn = 0): predicted from echoes that all precede
    /// the turn, so no filter can know of it.
    pub turn_own: Mean,
}

impl Consistency {
    /// Adds one slot's NEES, `since_turn` slots after the latest turn.
    pub fn add(&mut self, nees: f64, since_turn: Option<usize>) {
        match since_turn {
            Some(k) if k < TURN_SLOTS => {
                self.turn.add(nees);
                if k == 0 {
                    self.turn_own.add(nees);
                }
            }
            _ => self.straight.add(nees),
        }
    }

    /// Over slots given as (NEES, slots since the latest turn); slots without a NEES (schemes
    /// without a tracker) are skipped.
    pub fn of(slots: impl IntoIterator<Item = (Option<f64>, Option<usize>)>) -> Self {
        let mut c = Self::default();
        for (nees, since_turn) in slots {
            if let Some(x) = nees {
                c.add(x, since_turn);
            }
        }
        c
    }
}

impl Consistency {
    /// Over the slots of closed-loop runs ([`SlotMetrics::nees_pos`], `since_turn`).
    pub fn of_slots<'a>(slots: impl IntoIterator<Item = &'a SlotMetrics>) -> Self {
        Self::of(slots.into_iter().map(|s| (s.nees_pos, s.since_turn)))
    }
}

/// Both means and their slot counts, in one line (the reproduction's summary).
impl std::fmt::Display for Consistency {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show = |m: &Mean| {
            m.mean()
                .map_or("-".into(), |x| format!("{x:.2} ({} slots)", m.count))
        };
        write!(
            f,
            "straight legs {}, the {TURN_SLOTS} slots after each turn {} (the turn's own slot {})",
            show(&self.straight),
            show(&self.turn),
            show(&self.turn_own)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turns_are_the_first_slots_past_the_interior_waypoints() {
        // (0, 0) - (100, 0) - (100, 50) at 10 m/s (15 slots of 1 s), flown either way: one turn
        // after the first leg of 100 m or 50 m, at t = 10 s or 5 s (a slot boundary: that slot
        // still flies the first leg).
        let users = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(100.0, 50.0, 0.0),
        ];
        let r = Route::over_users(&users, 50.0, 15, 1.0).unwrap();
        assert!((r.speed() - 10.0).abs() < 1e-12);
        let first_leg = (r.waypoints()[1] - r.waypoints()[0]).norm();
        let turn = (first_leg / 10.0).round() as usize + 1;
        assert_eq!(turn_slots(&r, 1.0), vec![turn]);
        let v = |n: usize| r.state_at(n as f64).fixed_rows::<3>(3).into_owned();
        assert_eq!(v(turn - 1), v(1), "the slot before is on the first leg");
        assert!(
            (v(turn) - v(turn - 1)).norm() > 1.0,
            "the turn's slot is on the second"
        );
        assert_eq!(since_turn(&r, 1.0, turn - 1), None);
        assert_eq!(since_turn(&r, 1.0, turn), Some(0));
        assert_eq!(since_turn(&r, 1.0, turn + 4), Some(4));
        let mut c = Consistency::default();
        for n in 1..=15 {
            let k = since_turn(&r, 1.0, n);
            c.add(
                if k.is_some_and(|k| k < TURN_SLOTS) {
                    9.0
                } else {
                    1.0
                },
                k,
            );
        }
        assert_eq!(c.turn.count, TURN_SLOTS);
        assert_eq!(c.turn.mean(), Some(9.0));
        assert_eq!((c.turn_own.count, c.turn_own.mean()), (1, Some(9.0)));
        assert_eq!(c.straight.mean(), Some(1.0));
        assert_eq!(c.straight.count, 15 - TURN_SLOTS);
        assert_eq!(
            nees(
                &Matrix3::from_diagonal(&Vector3::new(4.0, 1.0, 0.25)),
                &Vector3::new(2.0, 1.0, 0.5)
            ),
            Some(3.0)
        );
    }
}
