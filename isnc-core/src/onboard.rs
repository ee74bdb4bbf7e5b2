//! What the I-UAV keeps on board across slots (parameters, the GU positions, the tracker, the
//! navigator) and the on-board stages of a slot as its methods (docs/design.md §2):
//!
//! ```text
//! predict:         eq. StatePrediction, CovarianceMatrixPrediction
//! navigate:        eq. Navigation_Destination, NavProblemFormulationII / III
//! predict_wiretap: eq. PredictedChannel, PredictedChannel_Para
//! error_bound:     sigma_h^2 = margin * DNN(C_pos, q_e[n|n-1], q_b[n])  (Fig. ChannelPredictModel)
//! allocation_problem + allocation::allocate: eq. ProblemFormulation, correlation scheduling
//! feed:            eq. StateTracking, KalmanGain, CovPosteriorMSE
//! ```
//!
//! The slot composes them in one place, [`crate::pipeline::Pipeline::run_slot`]; a scheme that
//! differs replaces one of them there ([`crate::pipeline::Stages`]).

use crate::allocation::SlotProblem;
use crate::array::{direction_cosines, steering_from_cosines, Steering};
use crate::bound::{self, BoundInput};
use crate::channel;
use crate::navigation::{self, NavConfig, NavPlan, Navigator};
use crate::params::Params;
use crate::state::{position, OwnState, TargetState};
use crate::tracking::{Measurement, PosteriorInformation, Tracker, TrackerConfig, UpdateReport};
use crate::{Error, Real, K_MAX};
use nalgebra::{Complex, Matrix6, Vector3};

/// The predicted wiretap channel of slot n (eq. PredictedChannel) and the steering vector
/// toward the predicted E-UAV (the sensing direction of the AN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WiretapPrediction<T: Real> {
    /// h^_be\[n|n-1\] = beta0 / d^_e a(q^_e\[n|n-1\] - q_b\[n\]).
    pub h_be: Steering<T>,
    /// a(q^_e\[n|n-1\] - q_b\[n\]).
    pub a_e: Steering<T>,
}

/// Everything the I-UAV keeps across slots: parameters, the GU positions, the tracker and the
/// navigator.
#[derive(Debug, Clone, Copy)]
pub struct Onboard<T: Real> {
    params: Params<T>,
    users: [Vector3<T>; K_MAX],
    q_com: Vector3<T>,
    tracker: Tracker<T>,
    navigator: Navigator<T>,
    bound_margin: T,
    bound_input: BoundInput,
}

impl<T: Real> Onboard<T> {
    /// The on-board state for validated `params`, GU positions `users`, and the initial E-UAV
    /// estimate `x0` with covariance `p0`.
    pub fn new(
        params: Params<T>,
        users: [Vector3<T>; K_MAX],
        tracker: TrackerConfig<T>,
        navigation: NavConfig<T>,
        x0: TargetState<T>,
        p0: Matrix6<T>,
    ) -> Result<Self, Error> {
        params.validate()?;
        for u in users.iter().take(params.users) {
            for x in u.iter() {
                crate::finite(*x, "user position")?;
            }
        }
        Ok(Self {
            params,
            users,
            q_com: params.communication_point(&users),
            tracker: Tracker::new(tracker, params.slot_s, x0, p0)?,
            navigator: Navigator::new(navigation)?,
            bound_margin: T::one(),
            bound_input: BoundInput::Covariance,
        })
    }

    /// With the factor `margin` (> 0, finite) on the DNN's sigma_h^2: a coverage setting of the
    /// bound, traded against securely served users (1 = the network as trained).
    pub fn with_bound_margin(mut self, margin: T) -> Result<Self, Error> {
        if !(margin.is_finite() && margin > T::zero()) {
            return Err(Error::InvalidParameter {
                field: "bound_margin",
                reason: "must be positive and finite",
            });
        }
        self.bound_margin = margin;
        Ok(self)
    }

    /// The factor on the DNN's sigma_h^2 ([`Onboard::with_bound_margin`]).
    pub fn bound_margin(&self) -> T {
        self.bound_margin
    }

    /// With the bound fed as `input` says (default: the whole covariance and the calibrated
    /// margin; [`BoundInput::Paper`]: the paper's diagonal, no margin).
    pub fn with_bound_input(mut self, input: BoundInput) -> Self {
        self.bound_input = input;
        self
    }

    /// What the bound is fed ([`Onboard::with_bound_input`]).
    pub fn bound_input(&self) -> BoundInput {
        self.bound_input
    }

    /// The GU positions (entries past `params.users` are zero).
    pub fn users(&self) -> &[Vector3<T>; K_MAX] {
        &self.users
    }

    /// The communication point q_Com of eq. Navigation_Destination.
    pub fn communication_point(&self) -> &Vector3<T> {
        &self.q_com
    }

    /// The navigator.
    pub fn navigator(&self) -> &Navigator<T> {
        &self.navigator
    }

    /// The parameters.
    pub fn params(&self) -> &Params<T> {
        &self.params
    }

    /// The tracker (posterior of the last slot, prediction of the current one).
    pub fn tracker(&self) -> &Tracker<T> {
        &self.tracker
    }

    /// Stage 1: the EKF prediction of slot n.
    pub fn predict(&mut self) {
        self.tracker.predict();
    }

    /// Stage 2: navigation from the own state (q_b\[n-1\], v_b\[n-1\]) toward the destination point.
    pub fn navigate(&self, own_prev: &OwnState<T>) -> Result<NavPlan<T>, Error> {
        let q_pred = position(self.tracker.predicted());
        let dest = navigation::destination(&self.params, &self.q_com, &q_pred);
        let eve = navigation::eve_horizon(&self.tracker);
        self.navigator.plan(&self.params, own_prev, &dest, &eve)
    }

    /// Stage 3: the predicted wiretap channel from the planned position `q_b`: one steering
    /// vector a_e, and h^_be = beta0 / d^_e a_e (exactly [`channel::los`]'s arithmetic).
    pub fn predict_wiretap(&self, q_b: &Vector3<T>) -> Result<WiretapPrediction<T>, Error> {
        let q_pred = position(self.tracker.predicted());
        let (u, v, d) = direction_cosines(&(q_pred - q_b))?;
        let a_e = steering_from_cosines(u, v);
        Ok(WiretapPrediction {
            h_be: a_e * Complex::new(self.params.beta0 / d, T::zero()),
            a_e,
        })
    }

    /// Stage 4: the bound sigma_h^2 on the wiretap prediction error: the int8 network, fed the
    /// predicted position and its covariance ([`Tracker::bound_covariance`]) as
    /// [`Onboard::bound_input`] says, times the bound margin.
    pub fn error_bound(&self, q_b: &Vector3<T>) -> Result<T, Error> {
        let q_e = position(self.tracker.predicted());
        let c = self.tracker.bound_covariance();
        let s = bound::error_bound(&self.params, &q_e, &c, q_b, self.bound_input)?;
        Ok(s * self.bound_margin)
    }

    /// The allocation problem of the slot for the planned own state, with the posterior
    /// information `info` (on board: [`Tracker::information`] at `own`).
    pub fn allocation_problem(
        &self,
        own: &OwnState<T>,
        wiretap: &WiretapPrediction<T>,
        sigma_h2: T,
        info: PosteriorInformation<T>,
    ) -> Result<SlotProblem<T>, Error> {
        let mut problem = SlotProblem::zeroed(self.params);
        self.allocation_problem_into(own, wiretap, sigma_h2, info, &mut problem)?;
        Ok(problem)
    }

    /// [`Onboard::allocation_problem`] written into `out` (the ~1.9 KiB problem is not copied
    /// through the firmware's stack); on an error `out` is partly written.
    pub fn allocation_problem_into(
        &self,
        own: &OwnState<T>,
        wiretap: &WiretapPrediction<T>,
        sigma_h2: T,
        info: PosteriorInformation<T>,
        out: &mut SlotProblem<T>,
    ) -> Result<(), Error> {
        out.params = self.params;
        out.h_be = wiretap.h_be;
        out.sigma_h2 = sigma_h2;
        out.info = info;
        out.a_e = wiretap.a_e;
        channel::user_channels_into(&self.params, &own.q, &self.users, &mut out.h)
    }

    /// Stage 6: feeds slot n's echo (None when missed), received at own state `own` with the AN
    /// beam `w_e` actually transmitted. With `params` other than the planning ones (e.g. a
    /// reduced MF gain) use [`Onboard::feed_with`].
    pub fn feed(
        &mut self,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        let params = self.params;
        self.tracker.update(&params, echo, own, w_e)
    }

    /// [`Onboard::feed`] with other sensing parameters (SCSS: G_MF scaled by delta_Sen).
    pub fn feed_with(
        &mut self,
        params: &Params<T>,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        self.tracker.update(params, echo, own, w_e)
    }
}
