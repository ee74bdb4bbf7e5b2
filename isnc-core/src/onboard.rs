//! What the I-UAV keeps on board across slots (its [`Config`], the tracker, the navigator) and
//! the on-board stages of a slot as its methods, each named as the pipeline names the stage
//! (docs/design.md §2):
//!
//! ```text
//! predict:   eq. StatePrediction, CovarianceMatrixPrediction
//! navigate:  eq. Navigation_Destination, NavProblemFormulationII / III
//! wiretap:   eq. PredictedChannel, PredictedChannel_Para
//! bound:     sigma_h^2 = margin * DNN(C_pos, q_e[n|n-1], q_b[n])  (Fig. ChannelPredictModel)
//! allocate:  the slot's problem (problem_into), then allocation::allocate_near
//!            (eq. ProblemFormulation, correlation scheduling; over the covariance's set
//!            with allocation::allocate_over_set when the mission asks for it)
//! update:    eq. StateTracking, KalmanGain, CovPosteriorMSE
//! ```
//!
//! The slot composes them in one place, [`crate::pipeline::Pipeline`]; a scheme that differs
//! replaces one of them there ([`crate::pipeline::Stages`]).

use crate::allocation::{EllipsoidSet, SlotProblem, SET_LEVEL, SET_RESIDUAL};
use crate::array::{direction_cosines, steering_from_cosines, Steering};
use crate::bound;
use crate::channel;
use crate::config::Config;
use crate::mission::{Mission, Uncertainty};
use crate::navigation::{self, NavPlan, Navigator};
use crate::params::Params;
use crate::state::{position, OwnState, TargetState};
use crate::tracking::{Measurement, PosteriorInformation, Tracker, UpdateReport};
use crate::{Error, Real, K_MAX};
use nalgebra::{Complex, Matrix3, Matrix6, Vector3};

/// The predicted wiretap channel of slot n (eq. PredictedChannel) and the steering vector
/// toward the predicted E-UAV (the sensing direction of the AN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WiretapPrediction<T: Real> {
    /// h^_be\[n|n-1\] = beta0 / d^_e a(q^_e\[n|n-1\] - q_b\[n\]).
    pub h_be: Steering<T>,
    /// a(q^_e\[n|n-1\] - q_b\[n\]).
    pub a_e: Steering<T>,
}

/// Everything the I-UAV keeps across slots: its configuration, the tracker and the navigator.
#[derive(Debug, Clone, Copy)]
pub struct Onboard<T: Real> {
    config: Config<T>,
    q_com: Vector3<T>,
    tracker: Tracker<T>,
    navigator: Navigator<T>,
}

impl<T: Real> Onboard<T> {
    /// The on-board state of `config` with the initial E-UAV estimate `x0` and its covariance
    /// `p0`.
    pub fn new(config: Config<T>, x0: TargetState<T>, p0: Matrix6<T>) -> Result<Self, Error> {
        let params = config.params();
        Ok(Self {
            q_com: params.communication_point(config.users()),
            tracker: Tracker::new(*config.tracker(), params.slot_s, x0, p0)?,
            navigator: Navigator::new(*config.navigation(), config.mission().look_ahead)?,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config<T> {
        &self.config
    }

    /// The parameters (Table I).
    pub fn params(&self) -> &Params<T> {
        self.config.params()
    }

    /// The mission (lambda, omega, L, bound margin).
    pub fn mission(&self) -> &Mission<T> {
        self.config.mission()
    }

    /// The GU positions (entries past `params.users` are zero).
    pub fn users(&self) -> &[Vector3<T>; K_MAX] {
        self.config.users()
    }

    /// The communication point q_Com of eq. Navigation_Destination.
    pub fn communication_point(&self) -> &Vector3<T> {
        &self.q_com
    }

    /// The navigator.
    pub fn navigator(&self) -> &Navigator<T> {
        &self.navigator
    }

    /// The tracker (posterior of the last slot, prediction of the current one).
    pub fn tracker(&self) -> &Tracker<T> {
        &self.tracker
    }

    /// Stage predict: the EKF prediction of slot n.
    pub fn predict(&mut self) {
        self.tracker.predict();
    }

    /// Stage navigate: from the own state (q_b\[n-1\], v_b\[n-1\]) toward the destination point
    /// of the predicted E-UAV position.
    pub fn navigate(&self, own_prev: &OwnState<T>) -> Result<NavPlan<T>, Error> {
        let q_pred = position(self.tracker.predicted());
        let eve = navigation::eve_horizon(&self.tracker);
        self.navigate_toward(own_prev, &q_pred, &eve)
    }

    /// [`Onboard::navigate`] for an E-UAV at `q_e` now and at `eve[l]` l + 1 slots ahead (a
    /// scheme that knows the E-UAV's flight plans with it).
    pub fn navigate_toward(
        &self,
        own_prev: &OwnState<T>,
        q_e: &Vector3<T>,
        eve: &[Vector3<T>],
    ) -> Result<NavPlan<T>, Error> {
        let dest = navigation::destination(self.mission().chase, &self.q_com, q_e);
        self.navigator.plan(self.params(), own_prev, &dest, eve)
    }

    /// Stage wiretap: the predicted wiretap channel from the planned position `q_b`: one
    /// steering vector a_e, and h^_be = beta0 / d^_e a_e (exactly [`channel::los`]'s
    /// arithmetic).
    pub fn wiretap(&self, q_b: &Vector3<T>) -> Result<WiretapPrediction<T>, Error> {
        let q_pred = position(self.tracker.predicted());
        let (u, v, d) = direction_cosines(&(q_pred - q_b))?;
        let a_e = steering_from_cosines(u, v);
        Ok(WiretapPrediction {
            h_be: a_e * Complex::new(self.params().beta0 / d, T::zero()),
            a_e,
        })
    }

    /// Stage bound: sigma_h^2 on the wiretap prediction error at the planned `q_b`, for the
    /// predicted position and its covariance ([`Tracker::bound_covariance`]).
    pub fn bound(&self, q_b: &Vector3<T>) -> Result<T, Error> {
        let q_e = position(self.tracker.predicted());
        self.bound_of(&q_e, &self.tracker.bound_covariance(), q_b)
    }

    /// sigma_h^2 = margin x the int8 network's bound for the inputs `q_e`, `covariance`, `q_b`,
    /// fed as the mission's [`Mission::bound_input`] says (the one place the mission's bound
    /// settings are applied).
    pub fn bound_of(
        &self,
        q_e: &Vector3<T>,
        covariance: &Matrix3<T>,
        q_b: &Vector3<T>,
    ) -> Result<T, Error> {
        let m = self.mission();
        let s = bound::error_bound(self.params(), q_e, covariance, q_b, m.bound_input)?;
        Ok(s * m.bound_margin)
    }

    /// The posterior information of the slot at the planned own state `own` (eq.
    /// CovPosteriorMSEInverse), [`Tracker::information`].
    pub fn information(&self, own: &OwnState<T>) -> Result<PosteriorInformation<T>, Error> {
        self.tracker.information(self.params(), own)
    }

    /// The allocation problem of the slot (the one place it is built), written into `out`: the
    /// users' channels from the planned own state, the wiretap prediction, sigma_h^2, the
    /// posterior information `info`, the mission's omega and, when the mission asks for the
    /// covariance's set ([`Uncertainty::Ellipsoid`]), that set around the prediction from the
    /// planned position ([`EllipsoidSet::around`] at [`SET_LEVEL`], [`SET_RESIDUAL`]). On an
    /// error `out` is partly written.
    pub fn problem_into(
        &self,
        own: &OwnState<T>,
        wiretap: &WiretapPrediction<T>,
        sigma_h2: T,
        info: PosteriorInformation<T>,
        out: &mut SlotProblem<T>,
    ) -> Result<(), Error> {
        out.params = *self.params();
        out.omega = self.mission().omega;
        out.h_be = wiretap.h_be;
        out.sigma_h2 = sigma_h2;
        out.info = info;
        out.a_e = wiretap.a_e;
        self.uncertainty_set_into(&own.q, &mut out.set)?;
        channel::user_channels_into(self.params(), &own.q, self.users(), &mut out.h)
    }

    /// The mission's uncertainty set from the planned `q_b` into `out` (`None` for the paper's
    /// ball). Out of line: the set's Jacobian and factor are off the stack the allocator runs on.
    #[inline(never)]
    fn uncertainty_set_into(
        &self,
        q_b: &Vector3<T>,
        out: &mut Option<EllipsoidSet<T>>,
    ) -> Result<(), Error> {
        *out = match self.mission().uncertainty {
            Uncertainty::Ball => None,
            Uncertainty::Ellipsoid => Some(EllipsoidSet::around(
                self.params().beta0,
                q_b,
                &position(self.tracker.predicted()),
                &self.tracker.bound_covariance(),
                (T::lit(SET_LEVEL), T::lit(SET_RESIDUAL)),
            )?),
        };
        Ok(())
    }

    /// Stage update: feeds slot n's echo (None when missed), received at own state `own` with
    /// the AN beam `w_e` actually transmitted. With sensing parameters other than the
    /// planning ones (e.g. a reduced MF gain) use [`Onboard::update_with`].
    pub fn update(
        &mut self,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        let params = *self.params();
        self.tracker.update(&params, echo, own, w_e)
    }

    /// [`Onboard::update`] with other sensing parameters (SCSS: G_MF scaled by delta_Sen).
    pub fn update_with(
        &mut self,
        params: &Params<T>,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        self.tracker.update(params, echo, own, w_e)
    }
}
