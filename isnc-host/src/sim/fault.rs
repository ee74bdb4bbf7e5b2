//! The fault kinds of `isnc stress` (issue 16): what each injects ([`crate::sim::world::Faults`]),
//! at three severities, inside one fault window of the run, and what "recovered" means.
//!
//! **The fault window** of a run of N slots is slots [N/3, N/3 + N/6) (paper: 62..=92); the
//! probabilistic and on-board faults act inside it, bursts and manoeuvres start at its first slot
//! and last as long as their severity says. [`FaultKind::last_slot`] is the fault's last slot.
//!
//! **Recovered** ([`recovered`]): within [`RECOVERY_SLOTS`] slots after the fault's last slot
//! e, the E-UAV position error |q_e - q^_e| is below [`TRACK_OK_M`] for [`SETTLE_SLOTS`]
//! consecutive slots (a run that ends earlier needs every remaining slot below it): a slot
//! n in (e, e + M] starts a settled stretch n..n+4.

use crate::sim::world::Faults;

/// Position error (m) under which the track counts as held.
pub const TRACK_OK_M: f64 = 10.0;
/// M: slots after the fault's end within which the track must settle.
pub const RECOVERY_SLOTS: usize = 20;
/// Consecutive slots under [`TRACK_OK_M`] that count as settled.
pub const SETTLE_SLOTS: usize = 5;

/// The fault window of a run of `slots` slots: (first slot, length).
pub fn window(slots: usize) -> (usize, usize) {
    ((slots / 3).max(1), (slots / 6).max(1))
}

/// One kind of fault of the stress grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// Echoes not detected with probability p.
    MissedEchoes,
    /// Heavy-tailed (Student-t, 2 d.o.f.) echo outliers x10 with probability p.
    Outliers,
    /// White INS noise on the own position (sd s) and velocity (sd s / 5 per second).
    InsNoise,
    /// A burst of consecutive lost slots (no echo).
    LostBurst,
    /// A triangular lateral detour of the E-UAV over 8 slots.
    Detour,
    /// The E-UAV speeds up for the window.
    SpeedChange,
    /// A NaN in one echo value with probability p.
    EchoNan,
    /// A +-inf in one echo value with probability p.
    EchoInf,
    /// A NaN or +-inf in the INS own state with probability p.
    InsNonFinite,
    /// A constant INS position bias.
    InsBias,
    /// An INS position drift growing linearly (with its velocity error).
    InsDrift,
    /// Slot timing jitter: true slot durations delta (1 + j u), u ~ U(-1, 1).
    TimingJitter,
    /// The E-UAV climbs over 10 slots and stays there.
    Climb,
    /// The E-UAV hovers.
    Hover,
    /// The E-UAV flies back along its route, then forward again.
    Reversal,
    /// Stale GU knowledge: every GU has moved.
    StaleGu,
    /// Missing GU channel knowledge: some GUs have no channel on board.
    MissingGu,
    /// The allocation stage fails with probability p.
    AllocatorFailure,
    /// The slot misses its deadline with probability p (allocation and update too late).
    DeadlineMiss,
    /// The bound DNN's positions are shifted out of its training box.
    BoundShift,
    /// The bound DNN is fed under-reported variances (an over-confident tracker).
    BoundVariance,
    /// Transmit elements fail (radiate nothing), unknown to the I-UAV.
    FailedElements,
    /// Several faults together: missed echoes, NaN echoes, outliers, INS bias, timing jitter,
    /// allocator failures, failed elements and a detour.
    Combined,
}

impl FaultKind {
    /// Every kind, in table order.
    pub const ALL: [FaultKind; 23] = [
        FaultKind::MissedEchoes,
        FaultKind::Outliers,
        FaultKind::InsNoise,
        FaultKind::LostBurst,
        FaultKind::Detour,
        FaultKind::SpeedChange,
        FaultKind::EchoNan,
        FaultKind::EchoInf,
        FaultKind::InsNonFinite,
        FaultKind::InsBias,
        FaultKind::InsDrift,
        FaultKind::TimingJitter,
        FaultKind::Climb,
        FaultKind::Hover,
        FaultKind::Reversal,
        FaultKind::StaleGu,
        FaultKind::MissingGu,
        FaultKind::AllocatorFailure,
        FaultKind::DeadlineMiss,
        FaultKind::BoundShift,
        FaultKind::BoundVariance,
        FaultKind::FailedElements,
        FaultKind::Combined,
    ];

    /// Number of severities of every kind.
    pub const SEVERITIES: usize = 3;

    /// The kind's name on the command line (`--kinds`) and in the tables.
    pub fn id(self) -> &'static str {
        match self {
            FaultKind::MissedEchoes => "missed-echoes",
            FaultKind::Outliers => "outliers",
            FaultKind::InsNoise => "ins-noise",
            FaultKind::LostBurst => "lost-burst",
            FaultKind::Detour => "detour",
            FaultKind::SpeedChange => "speed-change",
            FaultKind::EchoNan => "echo-nan",
            FaultKind::EchoInf => "echo-inf",
            FaultKind::InsNonFinite => "ins-nonfinite",
            FaultKind::InsBias => "ins-bias",
            FaultKind::InsDrift => "ins-drift",
            FaultKind::TimingJitter => "timing-jitter",
            FaultKind::Climb => "climb",
            FaultKind::Hover => "hover",
            FaultKind::Reversal => "reversal",
            FaultKind::StaleGu => "stale-gu",
            FaultKind::MissingGu => "missing-gu",
            FaultKind::AllocatorFailure => "allocator-failure",
            FaultKind::DeadlineMiss => "deadline-miss",
            FaultKind::BoundShift => "bound-shift",
            FaultKind::BoundVariance => "bound-variance",
            FaultKind::FailedElements => "failed-elements",
            FaultKind::Combined => "combined",
        }
    }

    /// The kind named `id` ([`FaultKind::id`]).
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == id)
    }

    /// The severity parameter of level `level` (0, 1, 2), in the unit of [`FaultKind::unit`].
    pub fn severity(self, level: usize) -> f64 {
        let s: [f64; 3] = match self {
            FaultKind::MissedEchoes => [0.3, 0.6, 0.9],
            FaultKind::Outliers => [0.05, 0.2, 0.5],
            FaultKind::InsNoise => [0.1, 0.5, 2.0],
            FaultKind::LostBurst => [5.0, 15.0, 30.0],
            FaultKind::Detour => [10.0, 30.0, 60.0],
            FaultKind::SpeedChange => [1.5, 2.0, 3.0],
            FaultKind::EchoNan | FaultKind::EchoInf | FaultKind::InsNonFinite => [0.05, 0.3, 1.0],
            FaultKind::InsBias => [0.1, 1.0, 10.0],
            FaultKind::InsDrift => [0.01, 0.1, 1.0],
            FaultKind::TimingJitter => [0.05, 0.2, 0.5],
            FaultKind::Climb => [10.0, 25.0, 50.0],
            FaultKind::Hover | FaultKind::Reversal => [5.0, 15.0, 30.0],
            FaultKind::StaleGu => [0.05, 0.5, 5.0],
            FaultKind::MissingGu => [1.0, 3.0, 10.0],
            FaultKind::AllocatorFailure | FaultKind::DeadlineMiss => [0.1, 0.5, 1.0],
            FaultKind::BoundShift => [50.0, 250.0, 1000.0],
            FaultKind::BoundVariance => [0.3, 0.1, 0.01],
            FaultKind::FailedElements => [1.0, 4.0, 8.0],
            FaultKind::Combined => [1.0, 2.0, 3.0],
        };
        s[level.min(2)]
    }

    /// Whether a recording (`isnc_core::recording`) can carry the fault: the kinds that act in
    /// the world (what the sensors report, how the E-UAV and the radio behave). Not those that
    /// put non-finite reals into the sensor inputs (NaN/inf echoes, a non-finite INS), which the
    /// wire format refuses, nor those injected into the on-board stages (an allocator that fails
    /// or misses its deadline, GUs missing on board, a shifted bound input, and the combined
    /// kind that has some of them), which a replay of the inputs cannot reproduce; `isnc
    /// stress` and the fuzz tests cover those on the host.
    pub fn recordable(self) -> bool {
        !matches!(
            self,
            FaultKind::EchoNan
                | FaultKind::EchoInf
                | FaultKind::InsNonFinite
                | FaultKind::MissingGu
                | FaultKind::AllocatorFailure
                | FaultKind::DeadlineMiss
                | FaultKind::BoundShift
                | FaultKind::BoundVariance
                | FaultKind::Combined
        )
    }

    /// The unit of the severity parameter.
    pub fn unit(self) -> &'static str {
        match self {
            FaultKind::MissedEchoes
            | FaultKind::Outliers
            | FaultKind::EchoNan
            | FaultKind::EchoInf
            | FaultKind::InsNonFinite
            | FaultKind::AllocatorFailure
            | FaultKind::DeadlineMiss => "p",
            FaultKind::InsNoise => "m sd",
            FaultKind::LostBurst | FaultKind::Hover | FaultKind::Reversal => "slots",
            FaultKind::Detour | FaultKind::Climb | FaultKind::StaleGu | FaultKind::BoundShift => {
                "m"
            }
            FaultKind::InsBias => "m",
            FaultKind::InsDrift => "m/slot",
            FaultKind::SpeedChange => "x speed",
            FaultKind::TimingJitter => "j",
            FaultKind::MissingGu => "GUs",
            FaultKind::BoundVariance => "x variance",
            FaultKind::FailedElements => "of 16 elements",
            FaultKind::Combined => "level",
        }
    }

    /// The faults of level `level` in a run of `slots` slots.
    pub fn faults(self, level: usize, slots: usize) -> Faults {
        let (start, len) = window(slots);
        let s = self.severity(level);
        let n = s.round() as usize;
        let windowed = Faults {
            window_start: start,
            window_len: len,
            ..Faults::default()
        };
        let manoeuvre = Faults {
            manoeuvre_slot: start,
            ..Faults::default()
        };
        match self {
            FaultKind::MissedEchoes => Faults {
                missed_echo_prob: s,
                ..windowed
            },
            FaultKind::Outliers => Faults {
                outlier_prob: s,
                outlier_scale: 10.0,
                ..windowed
            },
            FaultKind::InsNoise => Faults {
                ins_position_sd: s,
                ins_velocity_sd: s / 5.0,
                ..windowed
            },
            FaultKind::LostBurst => Faults {
                burst_start: start,
                burst_len: n,
                ..Faults::default()
            },
            FaultKind::Detour => Faults {
                detour_m: s,
                manoeuvre_len: 8,
                ..manoeuvre
            },
            FaultKind::SpeedChange => Faults {
                speed_factor: s,
                speed_slots: len,
                ..manoeuvre
            },
            FaultKind::EchoNan => Faults {
                echo_nan_prob: s,
                ..windowed
            },
            FaultKind::EchoInf => Faults {
                echo_inf_prob: s,
                ..windowed
            },
            FaultKind::InsNonFinite => Faults {
                ins_nonfinite_prob: s,
                ..windowed
            },
            FaultKind::InsBias => Faults {
                ins_bias_m: s,
                ..windowed
            },
            FaultKind::InsDrift => Faults {
                ins_drift_m: s,
                ..windowed
            },
            FaultKind::TimingJitter => Faults {
                slot_jitter: s,
                ..windowed
            },
            FaultKind::Climb => Faults {
                climb_m: s,
                manoeuvre_len: 10,
                ..manoeuvre
            },
            FaultKind::Hover => Faults {
                hover_slots: n,
                ..manoeuvre
            },
            FaultKind::Reversal => Faults {
                reverse_slots: n,
                ..manoeuvre
            },
            FaultKind::StaleGu => Faults {
                gu_shift_m: s,
                ..windowed
            },
            FaultKind::MissingGu => Faults {
                missing_users: n,
                ..windowed
            },
            FaultKind::AllocatorFailure => Faults {
                allocator_fail_prob: s,
                ..windowed
            },
            FaultKind::DeadlineMiss => Faults {
                deadline_miss_prob: s,
                ..windowed
            },
            FaultKind::BoundShift => Faults {
                bound_shift_m: s,
                ..windowed
            },
            FaultKind::BoundVariance => Faults {
                bound_variance_scale: s,
                ..windowed
            },
            FaultKind::FailedElements => Faults {
                failed_elements: n,
                ..windowed
            },
            FaultKind::Combined => {
                let l = level.min(2);
                Faults {
                    missed_echo_prob: [0.2, 0.4, 0.6][l],
                    echo_nan_prob: [0.05, 0.1, 0.2][l],
                    outlier_prob: [0.05, 0.1, 0.2][l],
                    outlier_scale: 10.0,
                    ins_bias_m: [0.1, 0.5, 2.0][l],
                    slot_jitter: [0.05, 0.1, 0.2][l],
                    allocator_fail_prob: [0.1, 0.2, 0.4][l],
                    failed_elements: [1, 2, 4][l],
                    manoeuvre_slot: start,
                    detour_m: [10.0, 20.0, 40.0][l],
                    manoeuvre_len: 8,
                    ..windowed
                }
            }
        }
    }

    /// The last slot at which the fault of level `level` acts in a run of `slots` slots.
    pub fn last_slot(self, level: usize, slots: usize) -> usize {
        let (start, len) = window(slots);
        let f = self.faults(level, slots);
        match self {
            FaultKind::LostBurst => f.burst_start + f.burst_len - 1,
            FaultKind::Detour => start + f.manoeuvre_len - 1,
            FaultKind::Climb => start + f.manoeuvre_len,
            FaultKind::Hover => start + f.hover_slots,
            FaultKind::Reversal => start + f.reverse_slots,
            _ => start + len - 1,
        }
    }
}

/// Whether a run recovered from a fault whose last slot is `last`, from its per-slot position
/// errors `errors[i]` of slot i + 1 (the module docs' definition).
pub fn recovered(errors: &[f64], last: usize) -> bool {
    let ok = |n: usize| errors.get(n - 1).is_some_and(|e| *e < TRACK_OK_M);
    let end = errors.len();
    (last + 1..=(last + RECOVERY_SLOTS).min(end)).any(|n| {
        let stretch = (n..n + SETTLE_SLOTS).filter(|&m| m <= end);
        stretch.clone().count() > 0 && stretch.into_iter().all(ok)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_distinct_and_named() {
        let mut ids: Vec<_> = FaultKind::ALL.iter().map(|k| k.id()).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), FaultKind::ALL.len());
        for k in FaultKind::ALL {
            assert_eq!(FaultKind::from_id(k.id()), Some(k));
            let f: Vec<_> = (0..3).map(|l| k.faults(l, 187)).collect();
            assert!(f.iter().all(|f| *f != Faults::default()), "{}", k.id());
            assert!(
                f[0] != f[1] && f[1] != f[2],
                "{}: severities differ",
                k.id()
            );
            assert!(k.last_slot(2, 187) + RECOVERY_SLOTS + SETTLE_SLOTS < 187);
        }
        assert_eq!(window(187), (62, 31));
    }

    #[test]
    fn recovery_needs_a_settled_stretch_within_m_slots() {
        // Fault ends at slot 10; error high until slot 25, then low.
        let mut e = vec![1.0; 60];
        for x in e.iter_mut().take(25).skip(9) {
            *x = 50.0;
        }
        assert!(recovered(&e, 10));
        // Low again only from slot 40: beyond M = 20 slots after 10.
        for x in e.iter_mut().take(39).skip(9) {
            *x = 50.0;
        }
        assert!(!recovered(&e, 10));
        // One bad slot inside every stretch of 5.
        let mut e = vec![1.0; 60];
        for n in (11..=60).step_by(4) {
            e[n - 1] = 50.0;
        }
        assert!(!recovered(&e, 10));
        // A run ending right after the fault: the remaining slots decide.
        assert!(recovered(&[1.0; 12], 10));
        assert!(!recovered(&[1.0; 10], 10));
    }
}
