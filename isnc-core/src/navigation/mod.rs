//! Online navigation of the I-UAV (Section III-A): the destination point, the strict multi-step
//! problem and its penalized fallback.
//!
//! * **Destination** (eq. Navigation_Destination): q_Des\[n\] = (1 - lambda) q_Com + lambda
//!   q_e\[n|n-1\] ([`destination`]).
//! * **Motion model** (eq. StatePredictionMulti-Step, constant acceleration a over the look-ahead):
//!   v_b\[n+l\] = v_b\[n-1\] + a (l+1) delta and
//!   q_b\[n+l\] = q_b\[n-1\] + v_b\[n-1\] (l+1) delta + a (l+1)^2 delta^2 / 2, for l = 0 .. L-1.
//!   Each component of q_b\[n+l\] is affine in the same component of a, with the positive
//!   coefficient c_l = (l+1)^2 delta^2 / 2.
//! * **Strict problem** (eq. NavProblemFormulationII): minimize ||q_Des - q_b\[n\]|| subject to
//!   C1 ||v_b\[n\]|| <= V_max, C2 |a_i| <= A_cc^i, C3 q_min <= q_b\[n+l\] <= q_max and C4 (collision)
//!   for every l < L. C4 as printed (max_i |q_e,i - q_b,i| >= d_min) is not convex: per step it
//!   is the union of six half-spaces s (q_b\[n+l\] - q_e\[n+l|n-1\])_k >= d_min (axis k, sign s),
//!   each of which implies it. The plan imposes one half-space per step ([`HalfSpace`]), chosen
//!   so the strict problem stays feasible with the smallest objective (`problem`):
//!   - L = 1: the best of the six convex problems, which is **exact** (C4 is their union);
//!   - L > 1: 6^L combinations are too many; the better of (i) docs/design.md §3's coasting
//!     choice (per step the axis and sign of the largest separation predicted with zero
//!     acceleration, first axis on ties, s = +1 for a zero separation) and (ii) one greedy pass over l = 0 .. L-1,
//!     each step taking the best of its six half-spaces given the earlier steps' choices with
//!     the later steps unconstrained (the coasting half-space first, kept on ties). So the plan
//!     is never worse, and never infeasible, where the coasting choice alone was feasible. Cost:
//!     at most 1 + 6 L strict problems, each at most 7 evaluations (below); a candidate whose
//!     box alone is farther from a* than the best so far is skipped unsolved.
//!
//!   With alpha = delta^2 / 2 the objective is alpha ||a - a*||, a* = (q_Des - q_b\[n-1\] -
//!   v_b\[n-1\] delta) / alpha the unconstrained optimum. C2, C3 and C4 are intervals on single
//!   components of a, so together a box [lo, hi]; C1 is the ball ||a - c|| <= r with
//!   c = -v_b\[n-1\] / delta, r = V_max / delta. The strict problem is the Euclidean projection of
//!   a* onto box ∩ ball. It is feasible iff lo <= hi on every axis and dist(c, box) <= r (exact
//!   comparisons in the working precision, no tolerance). Its solution is exact: with
//!   d = a* - c, the KKT point is a(tau) = clip(c + tau d, lo, hi) for the tau in [0, 1] where ||a(tau) - c|| = r (tau = 1 if
//!   clip(a*) already lies in the ball; tau = 1 / (1 + mu) for the ball multiplier mu).
//!   ||a(tau) - c||^2 is nondecreasing and, between the at most six breakpoints where a
//!   coordinate hits a face, equals K + tau^2 D: the breakpoints bracket the root and one square
//!   root gives it. At most seven evaluations.
//! * **Fallback** (eq. NavProblemFormulationIII) when every tried strict problem is infeasible:
//!   C1 and C2 stay hard; C3 and C4 become L1 penalties on their violations in metres, per step
//!   and per axis, with C4's coasting half-space (the one least violated at zero acceleration):
//!   minimize ||q_Des - q_b\[n\]|| + omega_C3 sum_l sum_i [(q_min,i - q_b,i\[n+l\])^+ +
//!   (q_b,i\[n+l\] - q_max,i)^+] + omega_C4 sum_l (d_min - s (q_b\[n+l\] - q_e\[n+l|n-1\])_k)^+.
//!   In a this is F(a) = alpha ||a - a*|| + sum_i Phi_i(a_i) over box C2 ∩ ball C1, Phi_i convex
//!   piecewise linear. Solved by two nested bracketed root searches (false position with the
//!   Illinois modification, bisection as safeguard) on monotone scalar conditions with an exact
//!   separable inner step, the plan within [`NavConfig::max_iterations`] (default 100)
//!   evaluations in all, the strict search's included (`fallback`; [`NavPlan::iterations`]):
//!   - the norm through its variational form alpha ||x|| = min_{t>0} alpha (||x||^2 / (2t) + t/2):
//!     for fixed t the problem is separable and each coordinate is the exact prox of the
//!     piecewise-linear Phi_i, clipped to C2; the value is convex in t and
//!     ||a(t) - a*|| / t is nonincreasing, so the root of ||a(t) - a*|| / t - 1 is t*, searched
//!     over [dist(a*, C2), max distance from a* to C2] (at most 12 evaluations per mu);
//!   - the ball through its multiplier mu >= 0 (the term mu/2 ||a - c||^2 joins the separable
//!     quadratic); ||a(mu) - c|| is nonincreasing in mu (skipped when mu = 0 already satisfies
//!     C1), so mu* is bracketed from alpha / r by factors of 16 and then searched until the
//!     feasible end is within `tolerance` of the sphere or the budget is spent. The returned
//!     point is always on the C1 side (in C1 ∩ C2 whatever the budget).
//!
//!   If C1 ∩ C2 is itself empty (only when the current speed exceeds V_max by more than the
//!   braking authority, e.g. an INS reading above the limit), the plan is the defined fallback
//!   [`NavMode::Braking`]: a = clip(-v_b\[n-1\] / delta) on C2, the point of C2 that brings the
//!   speed closest to V_max.
//!
//! Penalty weights omega_C3, omega_C4 are not given in the paper: defaults 10 and 100
//! (docs/design.md §3), configurable in [`NavConfig`].
//!
//! One slot, after [`Tracker::predict`]:
//!
//! ```
//! use isnc_core::navigation::{destination, NavConfig, Navigator};
//! use isnc_core::params::Params;
//! use isnc_core::state::OwnState;
//! use nalgebra::Vector3;
//!
//! let params = Params::<f32>::table_i();
//! let nav = Navigator::new(NavConfig::paper(), 5)?; // L = 5
//! let own = OwnState { q: Vector3::new(250.0, 250.0, 75.0), v: Vector3::new(5.0, 0.0, 0.0) };
//! // q_e[n+l|n-1], l < L = 5: `eve_horizon(&tracker)` in the loop; a hovering E-UAV here.
//! let eve = [Vector3::new(300.0, 260.0, 50.0); 5];
//! let q_com = Vector3::new(250.0, 250.0, 50.0); // params.communication_point(&users)
//! let q_des = destination(0.5, &q_com, &eve[0]); // lambda = 0.5
//! let plan = nav.plan(&params, &own, &q_des, &eve)?;
//! assert!(plan.feasible && plan.iterations <= 7 * (1 + 6 * 5));
//! // Fly plan.acceleration for one slot: plan.position, plan.velocity are q_b[n], v_b[n].
//! # Ok::<(), isnc_core::Error>(())
//! ```

mod fallback;
mod problem;
#[cfg(test)]
mod tests;

use crate::params::Params;
use crate::state::{position, OwnState};
use crate::tracking::Tracker;
use crate::{finite, Error, Real, L_MAX};
use nalgebra::Vector3;
use problem::{clip, Problem};

/// One of C4's six half-spaces at a look-ahead step: s (q_b\[n+l\] - q_e\[n+l|n-1\])_axis >= d_min
/// with s = +1 (`positive`) or -1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HalfSpace {
    /// The axis k (0 = x, 1 = y, 2 = z).
    pub axis: usize,
    /// s = +1: the I-UAV at least d_min above the E-UAV along the axis; s = -1: below.
    pub positive: bool,
}

impl HalfSpace {
    /// The six half-spaces in a fixed order: +x, -x, +y, -y, +z, -z.
    pub const ALL: [HalfSpace; 6] = [
        HalfSpace {
            axis: 0,
            positive: true,
        },
        HalfSpace {
            axis: 0,
            positive: false,
        },
        HalfSpace {
            axis: 1,
            positive: true,
        },
        HalfSpace {
            axis: 1,
            positive: false,
        },
        HalfSpace {
            axis: 2,
            positive: true,
        },
        HalfSpace {
            axis: 2,
            positive: false,
        },
    ];
}

/// Configuration of the navigator (the look-ahead L is the mission's,
/// [`crate::mission::Mission::look_ahead`], given to [`Navigator::new`]).
///
/// With the `serde` feature its file form is these field names, each optional (absent: the
/// value of [`NavConfig::paper`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        default,
        deny_unknown_fields,
        bound(
            serialize = "T: Real + serde::Serialize",
            deserialize = "T: Real + serde::Deserialize<'de>"
        )
    )
)]
pub struct NavConfig<T> {
    /// Penalty weight omega_C3 >= 0 on box violations in the fallback (per metre).
    pub omega_c3: T,
    /// Penalty weight omega_C4 >= 0 on collision violations in the fallback (per metre).
    pub omega_c4: T,
    /// Budget of a fallback plan's evaluations in all (>= 1): the strict search's, the
    /// feasibility test and the fallback's separable evaluations; the fallback gets what the
    /// other two left, at least one (so a penalized plan's [`NavPlan::iterations`] is at most
    /// max(`max_iterations`, strict search + 2)).
    pub max_iterations: u32,
    /// Relative width (of the initial bracket) at which a root search stops, in (0, 1);
    /// `None`: 16 machine epsilons of the scalar the navigator computes in (so the same
    /// configuration means the same thing in `f32` and `f64`).
    pub tolerance: Option<T>,
}

impl<T: Real> Default for NavConfig<T> {
    fn default() -> Self {
        Self::paper()
    }
}

impl<T: Real> NavConfig<T> {
    /// The paper's multi-step design: omega_C3 = 10, omega_C4 = 100 (docs/design.md §3), a
    /// fallback budget of 100 separable evaluations, root searches stopping at 16 machine
    /// epsilons of the bracket.
    pub fn paper() -> Self {
        Self {
            omega_c3: T::lit(10.0),
            omega_c4: T::lit(100.0),
            max_iterations: 100,
            tolerance: None,
        }
    }

    /// The root searches' relative stopping width ([`NavConfig::tolerance`] resolved).
    pub fn tolerance(&self) -> T {
        self.tolerance
            .unwrap_or_else(|| T::default_epsilon() * T::lit(16.0))
    }

    /// The same configuration in scalar `U` (the weights and a given tolerance rounded).
    pub fn cast<U: Real>(&self) -> NavConfig<U> {
        NavConfig {
            omega_c3: U::lit(self.omega_c3.to_f64()),
            omega_c4: U::lit(self.omega_c4.to_f64()),
            max_iterations: self.max_iterations,
            tolerance: self.tolerance.map(|t| U::lit(t.to_f64())),
        }
    }

    /// Checks the fields; the error names the field.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        for (field, w) in [("omega_c3", self.omega_c3), ("omega_c4", self.omega_c4)] {
            if !w.is_finite() || w < T::zero() {
                return bad(field, "must be finite and non-negative");
            }
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1");
        }
        let t = self.tolerance();
        if !t.is_finite() || t <= T::zero() || t >= T::one() {
            return bad("tolerance", "must lie in (0, 1)");
        }
        Ok(())
    }
}

/// Which problem produced a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavMode {
    /// The strict problem (eq. NavProblemFormulationII) was feasible: C1 to C4 hold.
    Strict,
    /// Every tried strict problem was infeasible; the penalized fallback (eq.
    /// NavProblemFormulationIII) was solved: C1 and C2 hold, C3/C4 are penalized.
    Penalized,
    /// Even C1 ∩ C2 is empty (speed above V_max beyond the braking authority): the point of C2
    /// nearest to the C1 ball, i.e. the strongest braking.
    Braking,
}

/// Constraint violations of a plan (0 = satisfied), evaluated on the motion model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violations<T> {
    /// C1: (||v_b\[n\]|| - V_max)^+ in m/s.
    pub c1: T,
    /// C2: max_i (|a_i| - A_cc^i)^+ in m/s^2.
    pub c2: T,
    /// C3: largest excursion of q_b\[n+l\] outside [q_min, q_max] over l < L and the axes, in m.
    pub c3: T,
    /// C4 as printed: max over l < L of (d_min - max_i |q_b,i\[n+l\] - q_e,i\[n+l|n-1\]|)^+ in m.
    pub c4: T,
}

impl<T: Real> Violations<T> {
    /// No violation (or none evaluated).
    pub fn none() -> Self {
        Self {
            c1: T::zero(),
            c2: T::zero(),
            c3: T::zero(),
            c4: T::zero(),
        }
    }
}

/// The navigation decision of one slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavPlan<T> {
    /// Acceleration a = q_b''\[n\] (m/s^2), held over the slot.
    pub acceleration: Vector3<T>,
    /// Predicted position q_b\[n\] = q_b\[n-1\] + v_b\[n-1\] delta + a delta^2 / 2 (m).
    pub position: Vector3<T>,
    /// Predicted velocity v_b\[n\] = v_b\[n-1\] + a delta (m/s).
    pub velocity: Vector3<T>,
    /// The strict problem was feasible (`mode == NavMode::Strict`).
    pub feasible: bool,
    /// Which problem produced the plan.
    pub mode: NavMode,
    /// Objective value at the plan: ||q_Des - q_b\[n\]|| (m), plus the fallback's penalties
    /// (with the collision restriction that is penalized) when `mode` is not strict.
    pub objective: T,
    /// Constraint violations at the plan.
    pub violations: Violations<T>,
    /// C4's half-space per look-ahead step (entries past L unused): the strict plan's choice,
    /// or the coasting choice the fallback penalizes.
    pub c4: [HalfSpace; L_MAX],
    /// Evaluations in all: of the box ∩ ball projections' g(tau) while choosing C4 (s, at most
    /// 7 (1 + 6 L)), plus one feasibility test (braking: s + 1), plus for the fallback its
    /// separable evaluations, at most max(1, [`NavConfig::max_iterations`] - s - 1). So a
    /// penalized plan takes at most max([`NavConfig::max_iterations`], s + 2): proof in
    /// `solve` (the fallback's budget is what s and the test left, at least one, and every
    /// pass of its searches evaluates at least once and stops at the budget).
    pub iterations: u32,
}

impl<T: Real> NavPlan<T> {
    /// The navigation stage's fallback: the strongest braking within C2 from own state `own`,
    /// a = clip(-v / delta, -a_max, a_max) per axis (0 on an axis whose velocity is NaN),
    /// q = q + v delta + a delta^2 / 2,
    /// v = v + a delta (mode [`NavMode::Braking`], infeasible, objective NaN, violations not
    /// evaluated: zero).
    pub fn braking(params: &Params<T>, own: &OwnState<T>) -> Self {
        let dt = params.slot_s;
        // A NaN velocity component (an INS fault) gives no direction to brake in: no
        // acceleration on that axis, so the command stays finite.
        let a = (-own.v / dt).zip_map(&params.a_max, |x, m| {
            if x.is_finite() || x > m || x < -m {
                x.clamp(-m, m)
            } else {
                T::zero()
            }
        });
        Self {
            acceleration: a,
            position: own.q + own.v * dt + a * (T::lit(0.5) * dt * dt),
            velocity: own.v + a * dt,
            feasible: false,
            mode: NavMode::Braking,
            objective: T::lit(f64::NAN),
            violations: Violations::none(),
            c4: Default::default(),
            iterations: 0,
        }
    }

    /// Hovering where the I-UAV is (the WNS baseline, Section IV-C): zero acceleration, the
    /// position held and the velocity zero (mode [`NavMode::Strict`], feasible, objective 0).
    pub fn hold(own: &OwnState<T>) -> Self {
        Self {
            acceleration: Vector3::zeros(),
            position: own.q,
            velocity: Vector3::zeros(),
            feasible: true,
            mode: NavMode::Strict,
            objective: T::zero(),
            violations: Violations::none(),
            c4: Default::default(),
            iterations: 0,
        }
    }

    /// The planned own state (q_b\[n\], v_b\[n\]).
    pub fn own(&self) -> OwnState<T> {
        OwnState {
            q: self.position,
            v: self.velocity,
        }
    }
}

/// The on-board navigator (eq. NavProblemFormulationII with fallback NavProblemFormulationIII).
#[derive(Debug, Clone, Copy)]
pub struct Navigator<T> {
    config: NavConfig<T>,
    look_ahead: usize,
}

/// eq. Navigation_Destination: q_Des\[n\] = (1 - lambda) q_Com + lambda q_e\[n|n-1\], lambda =
/// `chase` ([`crate::mission::Mission::chase`]).
pub fn destination<T: Real>(chase: T, q_com: &Vector3<T>, q_e_pred: &Vector3<T>) -> Vector3<T> {
    q_com * (T::one() - chase) + q_e_pred * chase
}

/// The E-UAV positions q_e\[n+l|n-1\] for l = 0 .. L_MAX-1 (eq. StatePredictionMulti-Step) from the
/// tracker's posterior of slot n-1.
pub fn eve_horizon<T: Real>(tracker: &Tracker<T>) -> [Vector3<T>; L_MAX] {
    core::array::from_fn(|l| position(&tracker.predict_ahead(l)))
}

impl<T: Real> Navigator<T> {
    /// A navigator with a validated configuration that looks `look_ahead` = L steps ahead
    /// (1 ..= [`L_MAX`]).
    pub fn new(config: NavConfig<T>, look_ahead: usize) -> Result<Self, Error> {
        config.validate()?;
        if look_ahead == 0 || look_ahead > L_MAX {
            return Err(Error::InvalidParameter {
                field: "look_ahead",
                reason: "must be between 1 and L_MAX = 8",
            });
        }
        Ok(Self { config, look_ahead })
    }

    /// The look-ahead L.
    pub fn look_ahead(&self) -> usize {
        self.look_ahead
    }

    /// The configuration.
    pub fn config(&self) -> &NavConfig<T> {
        &self.config
    }

    /// Plans slot n from the own state `own` = (q_b\[n-1\], v_b\[n-1\]), the destination q_Des\[n\]
    /// ([`destination`]) and the predicted E-UAV positions `eve[l]` = q_e\[n+l|n-1\] (at least L of
    /// them; [`eve_horizon`]). `params` must be validated ([`Params::validate`]).
    ///
    /// Solves the strict problem exactly; if it is infeasible, the penalized fallback by the
    /// nested bisections of the module docs; see [`NavPlan::iterations`] for the bound.
    /// Errors: non-finite inputs, fewer than L predictions, a non-finite result (inputs so
    /// large that the arithmetic overflows).
    pub fn plan(
        &self,
        params: &Params<T>,
        own: &OwnState<T>,
        destination: &Vector3<T>,
        eve: &[Vector3<T>],
    ) -> Result<NavPlan<T>, Error> {
        let eve = eve.get(..self.look_ahead).ok_or(Error::InvalidParameter {
            field: "eve",
            reason: "needs a predicted E-UAV position for each look-ahead step",
        })?;
        for x in own.q.iter() {
            finite(*x, "own position")?;
        }
        for x in own.v.iter() {
            finite(*x, "own velocity")?;
        }
        for x in destination.iter() {
            finite(*x, "destination")?;
        }
        for x in eve.iter().flat_map(|q| q.iter()) {
            finite(*x, "predicted E-UAV position")?;
        }
        let mut problem = Problem::new(params, own, destination, eve.len());
        problem.add_constraints(params, own, eve, &self.config);
        let (acceleration, mode, c4, iterations) = solve(&mut problem, &self.config);
        for x in acceleration.iter() {
            finite(*x, "planned acceleration")?;
        }
        let objective = match mode {
            NavMode::Strict => {
                problem.alpha * (acceleration - problem.a_star).norm_squared().root()
            }
            _ => problem.penalized_objective(&acceleration),
        };
        let dt = params.slot_s;
        Ok(NavPlan {
            acceleration,
            position: own.q + own.v * dt + acceleration * problem.alpha,
            velocity: own.v + acceleration * dt,
            feasible: mode == NavMode::Strict,
            mode,
            objective: finite(objective, "navigation objective")?,
            violations: violations(params, own, eve, &acceleration),
            c4,
            iterations,
        })
    }
}

/// The strict problem with C4's choice, else braking or the fallback: (acceleration, mode,
/// C4 half-spaces, evaluations). `problem`'s kinks are sorted here, when the strict problem
/// failed (the penalized objective and the fallback read them).
fn solve<T: Real>(
    problem: &mut Problem<T>,
    config: &NavConfig<T>,
) -> (Vector3<T>, NavMode, [HalfSpace; L_MAX], u32) {
    let (strict, evals) = problem.solve_strict();
    if let Some(s) = strict {
        return (s.a, NavMode::Strict, s.choice, evals.max(1));
    }
    problem.sort_kinks();
    let problem = &*problem;
    let mut coasting = [HalfSpace::default(); L_MAX];
    for (l, h) in coasting.iter_mut().enumerate().take(problem.steps()) {
        *h = problem.coasting_choice(l);
    }
    let (lo2, hi2) = problem.c2_box();
    let brake = clip(&problem.c, &lo2, &hi2);
    if (brake - problem.c).norm_squared() > problem.r2 {
        return (brake, NavMode::Braking, coasting, evals + 1);
    }
    // The plan's evaluations in all (NavPlan::iterations) stay within max_iterations: the
    // fallback gets what the strict search and the feasibility test left, at least one.
    let budget = config.max_iterations.saturating_sub(evals + 1).max(1);
    let (a, e) = problem.solve_penalized(config, budget, &brake);
    (a, NavMode::Penalized, coasting, evals + e + 1)
}

/// Violations of C1 .. C4 (printed C4) of acceleration `a` over the horizon of `eve`.
fn violations<T: Real>(
    params: &Params<T>,
    own: &OwnState<T>,
    eve: &[Vector3<T>],
    a: &Vector3<T>,
) -> Violations<T> {
    let dt = params.slot_s;
    let zero = T::zero();
    let c1 = ((own.v + a * dt).norm_squared().root() - params.v_max).at_least(zero);
    let c2 = (a.abs() - params.a_max).max().at_least(zero);
    let mut c3 = zero;
    let mut c4 = zero;
    for (l, q_e) in eve.iter().enumerate() {
        let t = T::lit((l + 1) as f64) * dt;
        let q = own.q + own.v * t + a * (t * t * T::lit(0.5));
        c3 = c3
            .at_least((params.q_min - q).max())
            .at_least((q - params.q_max).max());
        c4 = c4.at_least(params.d_min - (q - q_e).amax());
    }
    Violations { c1, c2, c3, c4 }
}
