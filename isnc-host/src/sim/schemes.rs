//! The schemes of Section IV-C, in one list ([`SCHEMES`]) that the run plan, the figures, the
//! summary and the claims all read. Each scheme is a [`Scheme`] (its name, what it is, its
//! figure style) and its stages ([`SchemeStages`], a [`Stages`] of its own):
//!
//! * **ISNC** ([`ISNC`]): the paper's design, the on-board stages unchanged.
//! * **GS** ([`GS`], genius): the I-UAV knows the true E-UAV state; it navigates toward the true
//!   E-UAV, its wiretap prediction is the true channel, sigma_h = 0, it neither senses nor
//!   tracks (NMSE 0).
//! * **WNS** ([`WNS`], without navigation): the I-UAV stays at its start; sensing and
//!   allocation as ISNC.
//! * **ISNC-E** ([`ISNC_SET`], beyond the paper): ISNC robust over the uncertainty set shaped by
//!   the tracker's covariance (`isnc_core::allocation::EllipsoidSet`: the position error's
//!   ellipsoid through the channel's Jacobian plus a residual ball) in place of the DNN's ball,
//!   allocated by `isnc_core::allocation::allocate_over_set`: the on-board stages with the
//!   mission's `Uncertainty::Ellipsoid`, so it flies on the board too; the bound's coverage is
//!   judged against the set.
//! * **SCSS** ([`SCSS`], separated): delta_Com = 0.7 of the slot for communication (rates
//!   scaled by 0.7, omega = 0), delta_Sen = 0.3 for sensing with the dedicated beam
//!   w_Sen = sqrt(p_max / M) a(predicted angles) and G_MF scaled by 0.3 (eq. MFsnrII,
//!   SensingVectorSCSS).
//!
//! **Adding a baseline** (e.g. GS with ISNC's navigation): a struct implementing [`Stages`]
//! (overriding the stages that differ) and [`SchemeStages`], and a [`Scheme`] entry in
//! [`SCHEMES`]. The reproduction runs every baseline at lambda = 0.5, L = 5 and omega = 0 and
//! 1, and the figures and the summary show it with its style.

use crate::error::Error;
use crate::figure::Marker;
use crate::sim::world::World;
use isnc_core::allocation::SlotProblem;
use isnc_core::array::{steering, Steering};
use isnc_core::channel;
use isnc_core::mission::{Mission, Uncertainty};
use isnc_core::navigation::NavPlan;
use isnc_core::onboard::{Onboard, WiretapPrediction};
use isnc_core::params::M_TX;
use isnc_core::pipeline::Stages;
use isnc_core::state::{position, OwnState};
use isnc_core::tracking::{Measurement, PosteriorInformation, UpdateKind, UpdateReport};
use isnc_core::{cast, Real, L_MAX};
use nalgebra::{Complex, Matrix6, Vector3};
use plotters::style::RGBColor;
use std::fmt;

/// How a scheme is drawn in the figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Its colour.
    pub color: RGBColor,
    /// Its marker (points and line-points series).
    pub marker: Marker,
}

/// The share of the slot a scheme senses and communicates in (SCSS splits the slot; the others
/// use all of it for both).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeSplit {
    /// delta_Sen / delta: the factor on the MF gain G_MF of the echo (eq. MFsnrII).
    pub sensing: f64,
    /// delta_Com / delta: the factor on the users' rates.
    pub communication: f64,
}

impl TimeSplit {
    /// The whole slot for both (the integrated schemes).
    pub const SHARED: Self = Self {
        sensing: 1.0,
        communication: 1.0,
    };
}

/// One scheme of Section IV-C: its names, what it is, its figure style and its stages.
pub struct Scheme {
    /// The short name in file names, cache keys and on the command line (`isnc`, `gs`, ...).
    pub id: &'static str,
    /// The paper's label (`ISNC`, `GS`, ...).
    pub label: &'static str,
    /// What it is, in one line (for the summary).
    pub about: &'static str,
    /// How the figures draw it.
    pub style: Style,
    stages: fn() -> Box<dyn SchemeStages<f64>>,
}

impl Scheme {
    /// The scheme's stages for one run (in `f64`, the host's arithmetic).
    pub fn stages(&self) -> Box<dyn SchemeStages<f64>> {
        (self.stages)()
    }

    /// The scheme named `id` ([`Scheme::id`]) in [`SCHEMES`].
    pub fn by_id(id: &str) -> Option<&'static Scheme> {
        SCHEMES.iter().copied().find(|s| s.id == id)
    }

    /// [`Scheme::by_id`], or an argument error of the flag `name` that lists the ids.
    pub fn named(id: &str, name: &'static str) -> Result<&'static Scheme, Error> {
        Self::by_id(id).ok_or_else(|| Error::Argument {
            name,
            message: format!(
                "{id:?}: expected one of {}",
                SCHEMES.map(|s| s.id).join(", ")
            ),
        })
    }

    /// Whether it knows the E-UAV's state ([`SchemeStages::knows_truth`]).
    pub fn knows_truth(&self) -> bool {
        self.stages().knows_truth()
    }

    /// Whether its objective weighs sensing at the run's omega (false: omega = 0 whatever
    /// the run asks, [`SchemeStages::mission`]).
    pub fn weighs_sensing(&self) -> bool {
        let asked = Mission {
            omega: 1.0,
            ..Mission::paper()
        };
        self.stages().mission(asked).omega == asked.omega
    }

    /// Every scheme but the proposed one: the baselines.
    pub fn baselines() -> impl Iterator<Item = &'static Scheme> {
        SCHEMES.iter().copied().filter(|s| s.id != ISNC.id)
    }
}

impl fmt::Debug for Scheme {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.id)
    }
}

impl PartialEq for Scheme {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id
    }
}

impl Eq for Scheme {}

/// The proposed design.
pub static ISNC: Scheme = Scheme {
    id: "isnc",
    label: "ISNC",
    about: "the proposed design: navigation, channel prediction, DNN bound, robust allocation, EKF on the AN's echoes",
    style: Style {
        color: RGBColor(31, 119, 180),
        marker: Marker::Circle,
    },
    stages: || Box::new(Isnc),
};

/// The genius scheme.
pub static GS: Scheme = Scheme {
    id: "gs",
    label: "GS",
    about:
        "genius: the true E-UAV state is known (perfect wiretap prediction, sigma_h = 0, NMSE 0)",
    style: Style {
        color: RGBColor(214, 39, 40),
        marker: Marker::Square,
    },
    stages: || Box::new(Genius::default()),
};

/// Without navigation.
pub static WNS: Scheme = Scheme {
    id: "wns",
    label: "WNS",
    about: "without navigation: the I-UAV stays at its start; sensing and allocation as ISNC",
    style: Style {
        color: RGBColor(44, 160, 44),
        marker: Marker::Triangle,
    },
    stages: || Box::new(Hold),
};

/// Separated sensing and communication.
pub static SCSS: Scheme = Scheme {
    id: "scss",
    label: "SCSS",
    about: "separated: 0.7 of the slot for communication (omega = 0), 0.3 for sensing with a dedicated beam",
    style: Style {
        color: RGBColor(255, 127, 14),
        marker: Marker::Cross,
    },
    stages: || Box::new(Separated),
};

/// ISNC over the covariance-shaped uncertainty set (beyond the paper).
pub static ISNC_SET: Scheme = Scheme {
    id: "isnc-set",
    label: "ISNC-E",
    about: "beyond the paper: ISNC robust over the set shaped by the tracker's covariance (the position error's ellipsoid through the channel's Jacobian plus a residual ball) in place of the DNN's ball",
    style: Style {
        color: RGBColor(140, 86, 75),
        marker: Marker::Square,
    },
    stages: || Box::new(IsncSet),
};

/// Every scheme, the proposed one first: the order of the figures and the tables.
pub static SCHEMES: [&Scheme; 5] = [&ISNC, &GS, &WNS, &SCSS, &ISNC_SET];

/// SCSS's time split (Table I: [delta_Sen, delta_Com] = [0.3, 0.7]).
pub const SCSS_SPLIT: TimeSplit = TimeSplit {
    sensing: 0.3,
    communication: 0.7,
};

/// A scheme's stages as the closed loop drives them: the [`Stages`] of the pipeline (with the
/// host's errors) and what the world needs to know of the scheme.
pub trait SchemeStages<T: Real>: Stages<T, Error = Error> {
    /// Before slot `n`: what the scheme may read of the world (the genius: the truth).
    fn begin(&mut self, _n: usize, _world: &World) {}

    /// Whether the scheme knows the E-UAV's state: then it neither senses (no echo is drawn)
    /// nor tracks (its estimate is the truth, its NMSE 0) and no bound's coverage is judged.
    fn knows_truth(&self) -> bool {
        false
    }

    /// The share of the slot it senses and communicates in.
    fn time_split(&self) -> TimeSplit {
        TimeSplit::SHARED
    }

    /// The mission it flies, given the run's (SCSS has no sensing weight: omega = 0).
    fn mission(&self, mission: Mission<f64>) -> Mission<f64> {
        mission
    }
}

/// ISNC: every stage on board.
#[derive(Debug, Clone, Copy, Default)]
pub struct Isnc;

impl<T: Real> Stages<T> for Isnc {
    type Error = Error;
}

impl<T: Real> SchemeStages<T> for Isnc {}

/// GS: the stages of an I-UAV that knows the E-UAV's state (set by [`SchemeStages::begin`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Genius {
    /// The true E-UAV position in this slot and the next L_MAX - 1.
    eve: [Vector3<f64>; L_MAX],
}

impl<T: Real> Stages<T> for Genius {
    type Error = Error;

    fn predict(&mut self, _onboard: &mut Onboard<T>) {}

    fn navigate(&mut self, onboard: &Onboard<T>, own: &OwnState<T>) -> Result<NavPlan<T>, Error> {
        let eve = self.eve.map(|q| q.map(cast));
        Ok(onboard.navigate_toward(own, &eve[0], &eve)?)
    }

    fn wiretap(
        &mut self,
        onboard: &Onboard<T>,
        q_b: &Vector3<T>,
    ) -> Result<WiretapPrediction<T>, Error> {
        // Perfect knowledge: the true channel and direction.
        let q_e = self.eve[0].map(cast);
        Ok(WiretapPrediction {
            h_be: channel::los(onboard.params().beta0, q_b, &q_e)?,
            a_e: steering(&(q_e - q_b))?,
        })
    }

    fn bound(&mut self, _onboard: &Onboard<T>, _q_b: &Vector3<T>) -> Result<T, Error> {
        Ok(T::zero())
    }

    fn information(
        &mut self,
        _onboard: &Onboard<T>,
        _own: &OwnState<T>,
    ) -> Result<PosteriorInformation<T>, Error> {
        // Perfect knowledge: a covariance that no echo changes.
        Ok(PosteriorInformation {
            prior_covariance: Matrix6::identity() * T::lit(1e-12),
            per_gain: Matrix6::zeros(),
        })
    }

    fn update(
        &mut self,
        _onboard: &mut Onboard<T>,
        _own: &OwnState<T>,
        _echo: Option<&Measurement<T>>,
        _w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        Ok(UpdateReport {
            kind: UpdateKind::Missed,
            nis: T::zero(),
            snr: T::zero(),
        })
    }
}

impl<T: Real> SchemeStages<T> for Genius {
    fn begin(&mut self, n: usize, world: &World) {
        self.eve = std::array::from_fn(|l| position(&world.eve(n + l)));
    }

    fn knows_truth(&self) -> bool {
        true
    }
}

/// WNS: the I-UAV holds its position.
#[derive(Debug, Clone, Copy, Default)]
pub struct Hold;

impl<T: Real> Stages<T> for Hold {
    type Error = Error;

    fn navigate(&mut self, _onboard: &Onboard<T>, own: &OwnState<T>) -> Result<NavPlan<T>, Error> {
        Ok(NavPlan::hold(own))
    }
}

impl<T: Real> SchemeStages<T> for Hold {}

/// SCSS: the dedicated sensing beam and the reduced MF gain of the sensing share.
#[derive(Debug, Clone, Copy, Default)]
pub struct Separated;

impl<T: Real> Stages<T> for Separated {
    type Error = Error;

    fn sensing_beam(
        &mut self,
        onboard: &Onboard<T>,
        wiretap: Option<&WiretapPrediction<T>>,
        _w_e: &Steering<T>,
    ) -> Steering<T> {
        // eq. SensingVectorSCSS: w_Sen = sqrt(p_max / M) a(predicted angles).
        let amplitude = (onboard.params().p_max / T::lit(M_TX as f64)).sqrt();
        wiretap.map_or_else(Steering::zeros, |w| {
            w.a_e * Complex::new(amplitude, T::zero())
        })
    }

    fn update(
        &mut self,
        onboard: &mut Onboard<T>,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        let mut sensing = *onboard.params();
        sensing.g_mf *= T::lit(SCSS_SPLIT.sensing);
        Ok(onboard.update_with(&sensing, own, echo, w_e)?)
    }
}

impl<T: Real> SchemeStages<T> for Separated {
    fn time_split(&self) -> TimeSplit {
        SCSS_SPLIT
    }

    fn mission(&self, mission: Mission<f64>) -> Mission<f64> {
        Mission {
            omega: 0.0,
            ..mission
        }
    }
}

/// ISNC-E: the on-board stages with the mission's uncertainty set the covariance's
/// ([`Uncertainty::Ellipsoid`]): the slot's problem carries the set
/// (`isnc_core::allocation::EllipsoidSet::around`, at the core's level and residual) and the
/// core allocates over it (`isnc_core::allocation::allocate_over_set`), on the host as on the
/// board.
#[derive(Debug, Clone, Copy, Default)]
pub struct IsncSet;

impl<T: Real> Stages<T> for IsncSet {
    type Error = Error;
}

impl<T: Real> SchemeStages<T> for IsncSet {
    fn mission(&self, mission: Mission<f64>) -> Mission<f64> {
        Mission {
            uncertainty: Uncertainty::Ellipsoid,
            ..mission
        }
    }
}

/// The allocation problem with the channels of the GUs in `missing` zeroed (they have no
/// channel on board).
pub(crate) fn without_users<T: Real>(problem: &SlotProblem<T>, missing: &[bool]) -> SlotProblem<T> {
    let mut reduced = *problem;
    for (h, m) in reduced.h.iter_mut().zip(missing) {
        if *m {
            *h = Steering::zeros();
        }
    }
    reduced
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_list_names_each_scheme_once_and_finds_it_by_id() {
        for (i, s) in SCHEMES.iter().enumerate() {
            assert_eq!(Scheme::by_id(s.id), Some(*s));
            assert!(SCHEMES[..i]
                .iter()
                .all(|t| t.id != s.id && t.label != s.label));
            assert!(SCHEMES[..i].iter().all(|t| t.style != s.style));
        }
        assert_eq!(Scheme::by_id("genius"), None);
        let baselines: Vec<&str> = Scheme::baselines().map(|s| s.label).collect();
        assert_eq!(baselines, ["GS", "WNS", "SCSS", "ISNC-E"]);
        let truth: Vec<&str> = SCHEMES
            .iter()
            .filter(|s| s.knows_truth())
            .map(|s| s.label)
            .collect();
        assert_eq!(truth, ["GS"]);
        let fixed: Vec<&str> = SCHEMES
            .iter()
            .filter(|s| !s.weighs_sensing())
            .map(|s| s.label)
            .collect();
        assert_eq!(fixed, ["SCSS"]);
    }
}
