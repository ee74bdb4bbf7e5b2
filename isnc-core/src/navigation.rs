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
//!   for every l < L. C4 as printed (max_i |q_e,i - q_b,i| >= d_min) is not convex; we impose its
//!   standard convex restriction (DESIGN §3): for each l take the axis k and sign s of the largest
//!   separation |q_b\[n+l\] - q_e\[n+l|n-1\]| predicted with zero acceleration (first axis on ties,
//!   s = +1 for a zero separation) and require s (q_b\[n+l\] - q_e\[n+l|n-1\])_k >= d_min, which
//!   implies the printed C4.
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
//! * **Fallback** (eq. NavProblemFormulationIII) when the strict problem is infeasible: C1 and C2
//!   stay hard; C3 and C4 become L1 penalties on their violations in metres, per step and per
//!   axis:
//!   minimize ||q_Des - q_b\[n\]|| + omega_C3 sum_l sum_i [(q_min,i - q_b,i\[n+l\])^+ +
//!   (q_b,i\[n+l\] - q_max,i)^+] + omega_C4 sum_l (d_min - s (q_b\[n+l\] - q_e\[n+l|n-1\])_k)^+.
//!   In a this is F(a) = alpha ||a - a*|| + sum_i Phi_i(a_i) over box C2 ∩ ball C1, Phi_i convex
//!   piecewise linear. Solved by two nested bisections on monotone scalar conditions with an
//!   exact separable inner step ([`NavPlan::iterations`] states the bound):
//!   - the norm through its variational form alpha ||x|| = min_{t>0} alpha (||x||^2 / (2t) + t/2):
//!     for fixed t the problem is separable and each coordinate is the exact prox of the
//!     piecewise-linear Phi_i, clipped to C2; the value is convex in t and
//!     ||a(t) - a*|| / t is nonincreasing, so bisection on ||a(t) - a*|| <= t finds t* over
//!     [dist(a*, C2), max distance from a* to C2];
//!   - the ball through its multiplier mu >= 0 (the term mu/2 ||a - c||^2 joins the separable
//!     quadratic); ||a(mu) - c|| is nonincreasing in mu (skipped when mu = 0 already satisfies
//!     C1), so mu* is bracketed from alpha / r by factors of 16 and bisected geometrically until
//!     the feasible end is within `tolerance` of the sphere. The returned point is always on
//!     the C1 side.
//!
//!   If C1 ∩ C2 is itself empty (only when the current speed exceeds V_max by more than the
//!   braking authority, e.g. an INS reading above the limit), the plan is the defined fallback
//!   [`NavMode::Braking`]: a = clip(-v_b\[n-1\] / delta) on C2, the point of C2 that brings the
//!   speed closest to V_max.
//!
//! Penalty weights omega_C3, omega_C4 are not given in the paper: defaults 10 and 100
//! (DESIGN §3), configurable in [`NavConfig`].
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
//! let nav = Navigator::new(NavConfig::paper())?; // L = 5
//! let own = OwnState { q: Vector3::new(250.0, 250.0, 75.0), v: Vector3::new(5.0, 0.0, 0.0) };
//! // q_e[n+l|n-1], l < L_MAX: `eve_horizon(&tracker)` in the loop; a hovering E-UAV here.
//! let eve = [Vector3::new(300.0, 260.0, 50.0); isnc_core::L_MAX];
//! let q_com = Vector3::new(250.0, 250.0, 50.0); // params.communication_point(&users)
//! let q_des = destination(&params, &q_com, &eve[0]);
//! let plan = nav.plan(&params, &own, &q_des, &eve)?;
//! assert!(plan.feasible && plan.iterations <= 7);
//! // Fly plan.acceleration for one slot: plan.position, plan.velocity are q_b[n], v_b[n].
//! # Ok::<(), isnc_core::Error>(())
//! ```

use crate::params::Params;
use crate::state::{position, OwnState};
use crate::tracking::Tracker;
use crate::{finite, Error, Real, L_MAX};
use nalgebra::Vector3;

/// Penalty kinks per axis: two C3 bounds and at most one C4 bound per look-ahead step.
const KINKS: usize = 3 * L_MAX;

/// Configuration of the navigator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavConfig<T> {
    /// Look-ahead L (number of future slots constrained by C3 and C4), 1 ..= [`L_MAX`].
    pub look_ahead: usize,
    /// Penalty weight omega_C3 >= 0 on box violations in the fallback (per metre).
    pub omega_c3: T,
    /// Penalty weight omega_C4 >= 0 on collision violations in the fallback (per metre).
    pub omega_c4: T,
    /// Bound on the steps of each bisection of the fallback (>= 1).
    pub max_iterations: u32,
    /// Relative width (of the initial bracket) at which a bisection stops, in (0, 1).
    pub tolerance: T,
}

impl<T: Real> NavConfig<T> {
    /// The paper's multi-step design: L = 5 (Section IV), omega_C3 = 10, omega_C4 = 100
    /// (DESIGN §3), bisections of at most 64 steps stopping at 16 machine epsilons of the
    /// bracket (about 48 steps in f64 and 20 in f32).
    pub fn paper() -> Self {
        Self {
            look_ahead: 5,
            omega_c3: T::lit(10.0),
            omega_c4: T::lit(100.0),
            max_iterations: 64,
            tolerance: T::default_epsilon() * T::lit(16.0),
        }
    }

    /// The same configuration in scalar `U` (the weights and the tolerance rounded).
    pub fn cast<U: Real>(&self) -> NavConfig<U> {
        NavConfig {
            look_ahead: self.look_ahead,
            omega_c3: U::lit(self.omega_c3.to_f64()),
            omega_c4: U::lit(self.omega_c4.to_f64()),
            max_iterations: self.max_iterations,
            tolerance: U::lit(self.tolerance.to_f64()),
        }
    }

    /// The same configuration with look-ahead `l`.
    pub fn with_look_ahead(mut self, l: usize) -> Self {
        self.look_ahead = l;
        self
    }

    /// Checks the fields; the error names the field.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        if self.look_ahead == 0 || self.look_ahead > L_MAX {
            return bad("look_ahead", "must be between 1 and L_MAX = 8");
        }
        for (field, w) in [("omega_c3", self.omega_c3), ("omega_c4", self.omega_c4)] {
            if !w.is_finite() || w < T::zero() {
                return bad(field, "must be finite and non-negative");
            }
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1");
        }
        if !self.tolerance.is_finite() || self.tolerance <= T::zero() || self.tolerance >= T::one()
        {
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
    /// The strict problem was infeasible; the penalized fallback (eq.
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
    /// Evaluations of the separable subproblem: at most 7 for the strict problem; for the
    /// fallback at most (max_iterations + 1)^2 + 1 (two nested bisections, one feasibility test).
    pub iterations: u32,
}

impl<T: Real> NavPlan<T> {
    /// The navigation stage's fallback: the strongest braking within C2 from own state `own`,
    /// a = clip(-v / delta, -a_max, a_max) per axis, q = q + v delta + a delta^2 / 2,
    /// v = v + a delta (mode [`NavMode::Braking`], infeasible, objective NaN, violations not
    /// evaluated: zero).
    pub fn braking(params: &Params<T>, own: &OwnState<T>) -> Self {
        let dt = params.slot_s;
        let a = (-own.v / dt).zip_map(&params.a_max, |x, m| x.clamp(-m, m));
        Self {
            acceleration: a,
            position: own.q + own.v * dt + a * (T::lit(0.5) * dt * dt),
            velocity: own.v + a * dt,
            feasible: false,
            mode: NavMode::Braking,
            objective: T::lit(f64::NAN),
            violations: Violations::none(),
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
}

/// eq. Navigation_Destination: q_Des\[n\] = (1 - lambda) q_Com + lambda q_e\[n|n-1\], lambda =
/// [`Params::chase`].
pub fn destination<T: Real>(
    params: &Params<T>,
    q_com: &Vector3<T>,
    q_e_pred: &Vector3<T>,
) -> Vector3<T> {
    q_com * (T::one() - params.chase) + q_e_pred * params.chase
}

/// The E-UAV positions q_e\[n+l|n-1\] for l = 0 .. L_MAX-1 (eq. StatePredictionMulti-Step) from the
/// tracker's posterior of slot n-1.
pub fn eve_horizon<T: Real>(tracker: &Tracker<T>) -> [Vector3<T>; L_MAX] {
    core::array::from_fn(|l| position(&tracker.predict_ahead(l)))
}

impl<T: Real> Navigator<T> {
    /// A navigator with a validated configuration.
    pub fn new(config: NavConfig<T>) -> Result<Self, Error> {
        config.validate()?;
        Ok(Self { config })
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
        let l = self.config.look_ahead;
        let eve = eve.get(..l).ok_or(Error::InvalidParameter {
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
        let problem = Problem::new(params, own, destination, eve, &self.config)?;
        let (acceleration, mode, iterations) = problem.solve(&self.config);
        for x in acceleration.iter() {
            finite(*x, "planned acceleration")?;
        }
        let objective = match mode {
            NavMode::Strict => problem.alpha * (acceleration - problem.a_star).norm(),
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
            iterations,
        })
    }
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
    let c1 = ((own.v + a * dt).norm() - params.v_max).max(zero);
    let c2 = (a.abs() - params.a_max).max().max(zero);
    let mut c3 = zero;
    let mut c4 = zero;
    for (l, q_e) in eve.iter().enumerate() {
        let t = T::lit((l + 1) as f64) * dt;
        let q = own.q + own.v * t + a * (t * t * T::lit(0.5));
        c3 = c3
            .max((params.q_min - q).max())
            .max((q - params.q_max).max());
        c4 = c4.max(params.d_min - (q - q_e).amax());
    }
    Violations { c1, c2, c3, c4 }
}

/// One L1 penalty kink on an acceleration component: `weight * (at - a)^+` (a lower bound) or
/// `weight * (a - at)^+` (an upper bound), in metres of objective.
#[derive(Debug, Clone, Copy)]
struct Kink<T> {
    at: T,
    weight: T,
    lower: bool,
}

impl<T: Real> Kink<T> {
    fn penalty(&self, a: T) -> T {
        let gap = if self.lower { self.at - a } else { a - self.at };
        self.weight * gap.max(T::zero())
    }
}

/// Everything the two problems know about one axis of the acceleration.
#[derive(Debug, Clone)]
struct Axis<T> {
    /// Strict box C2 ∩ C3 ∩ C4 on this component.
    lo: T,
    hi: T,
    /// C2 alone (the fallback's hard bound): |a_i| <= a_max.
    a_max: T,
    /// Penalty kinks sorted by `at`.
    kinks: heapless::Vec<Kink<T>, KINKS>,
    /// Slope of Phi_i left of every kink: minus the sum of the lower kinks' weights.
    slope0: T,
}

impl<T: Real> Axis<T> {
    fn new(a_max: T) -> Self {
        Self {
            lo: -a_max,
            hi: a_max,
            a_max,
            kinks: heapless::Vec::new(),
            slope0: T::zero(),
        }
    }

    fn push(&mut self, kink: Kink<T>) -> Result<(), Error> {
        self.kinks.push(kink).map_err(|_| Error::InvalidParameter {
            field: "look_ahead",
            reason: "more penalty kinks than L_MAX allows",
        })
    }

    fn finish(&mut self) {
        // Insertion sort: at most KINKS entries, and core's sort would add ~4 KiB of flash.
        let kinks = self.kinks.as_mut_slice();
        for i in 1..kinks.len() {
            let mut j = i;
            while j > 0 && kinks[j].at < kinks[j - 1].at {
                kinks.swap(j - 1, j);
                j -= 1;
            }
        }
        self.slope0 = T::zero();
        for k in self.kinks.iter().filter(|k| k.lower) {
            self.slope0 -= k.weight;
        }
    }

    fn clip_c2(&self, x: T) -> T {
        x.max(-self.a_max).min(self.a_max)
    }

    /// Phi_i(x): the sum of the kinks' penalties.
    fn penalty(&self, x: T) -> T {
        self.kinks
            .iter()
            .fold(T::zero(), |acc, k| acc + k.penalty(x))
    }

    /// argmin_x (x - m)^2 / (2 gamma) + Phi_i(x) over |x| <= a_max, exactly: the solution of
    /// m in x + gamma dPhi_i(x) (monotone in x), found by one scan over the sorted kinks, then
    /// clipped (exact in one dimension).
    fn prox(&self, m: T, gamma: T) -> T {
        let mut slope = self.slope0;
        for k in self.kinks.iter() {
            if m < k.at + gamma * slope {
                return self.clip_c2(m - gamma * slope);
            }
            slope += k.weight;
            if m <= k.at + gamma * slope {
                return self.clip_c2(k.at);
            }
        }
        self.clip_c2(m - gamma * slope)
    }
}

/// Clip each component of `x` to [lo, hi].
fn clip<T: Real>(x: &Vector3<T>, lo: &Vector3<T>, hi: &Vector3<T>) -> Vector3<T> {
    Vector3::from_fn(|i, _| x[i].max(lo[i]).min(hi[i]))
}

/// The navigation problem of one slot in acceleration coordinates.
struct Problem<T> {
    /// alpha = delta^2 / 2: q_b\[n\] = q_b\[n-1\] + v delta + alpha a.
    alpha: T,
    /// Unconstrained optimum a*.
    a_star: Vector3<T>,
    /// Ball C1: ||a - c|| <= r.
    c: Vector3<T>,
    r2: T,
    axes: [Axis<T>; 3],
}

impl<T: Real> Problem<T> {
    fn new(
        params: &Params<T>,
        own: &OwnState<T>,
        destination: &Vector3<T>,
        eve: &[Vector3<T>],
        config: &NavConfig<T>,
    ) -> Result<Self, Error> {
        let dt = params.slot_s;
        let half = T::lit(0.5);
        let alpha = dt * dt * half;
        let a_star = (destination - own.q - own.v * dt) / alpha;
        let c = -own.v / dt;
        let r = params.v_max / dt;
        let mut axes = [
            Axis::new(params.a_max.x),
            Axis::new(params.a_max.y),
            Axis::new(params.a_max.z),
        ];
        for (l, q_e) in eve.iter().enumerate() {
            let t = T::lit((l + 1) as f64) * dt;
            let cl = t * t * half;
            // Position with zero acceleration; q_b[n+l] = coast + cl a.
            let coast = own.q + own.v * t;
            for (i, axis) in axes.iter_mut().enumerate() {
                let lo = (params.q_min[i] - coast[i]) / cl;
                let hi = (params.q_max[i] - coast[i]) / cl;
                axis.lo = axis.lo.max(lo);
                axis.hi = axis.hi.min(hi);
                let weight = config.omega_c3 * cl;
                axis.push(Kink {
                    at: lo,
                    weight,
                    lower: true,
                })?;
                axis.push(Kink {
                    at: hi,
                    weight,
                    lower: false,
                })?;
            }
            // C4 restriction: axis and sign of the largest coasting separation.
            let sep = coast - q_e;
            let k = sep.iamax();
            let s = sep[k];
            let weight = config.omega_c4 * cl;
            if let Some(axis) = axes.get_mut(k) {
                if s >= T::zero() {
                    // (coast_k + cl a_k) - q_e,k >= d_min
                    let at = (params.d_min - s) / cl;
                    axis.lo = axis.lo.max(at);
                    axis.push(Kink {
                        at,
                        weight,
                        lower: true,
                    })?;
                } else {
                    // q_e,k - (coast_k + cl a_k) >= d_min
                    let at = (-params.d_min - s) / cl;
                    axis.hi = axis.hi.min(at);
                    axis.push(Kink {
                        at,
                        weight,
                        lower: false,
                    })?;
                }
            }
        }
        for axis in axes.iter_mut() {
            axis.finish();
        }
        Ok(Self {
            alpha,
            a_star,
            c,
            r2: r * r,
            axes,
        })
    }

    fn strict_box(&self) -> (Vector3<T>, Vector3<T>) {
        let [x, y, z] = &self.axes;
        (
            Vector3::new(x.lo, y.lo, z.lo),
            Vector3::new(x.hi, y.hi, z.hi),
        )
    }

    fn c2_box(&self) -> (Vector3<T>, Vector3<T>) {
        let [x, y, z] = &self.axes;
        let hi = Vector3::new(x.a_max, y.a_max, z.a_max);
        (-hi, hi)
    }

    /// F(a) = alpha ||a - a*|| + sum_i Phi_i(a_i), the fallback's objective (m).
    fn penalized_objective(&self, a: &Vector3<T>) -> T {
        let [x, y, z] = &self.axes;
        self.alpha * (a - self.a_star).norm() + x.penalty(a.x) + y.penalty(a.y) + z.penalty(a.z)
    }

    /// (acceleration, mode, separable evaluations).
    fn solve(&self, config: &NavConfig<T>) -> (Vector3<T>, NavMode, u32) {
        let (lo, hi) = self.strict_box();
        let box_ok = (0..3).all(|i| lo[i] <= hi[i]);
        if box_ok && (clip(&self.c, &lo, &hi) - self.c).norm_squared() <= self.r2 {
            let (a, evals) = project_box_ball(&self.a_star, &lo, &hi, &self.c, self.r2);
            return (a, NavMode::Strict, evals);
        }
        let (lo2, hi2) = self.c2_box();
        let brake = clip(&self.c, &lo2, &hi2);
        if (brake - self.c).norm_squared() > self.r2 {
            return (brake, NavMode::Braking, 1);
        }
        let (a, evals) = self.solve_penalized(config, &brake);
        (a, NavMode::Penalized, evals + 1)
    }

    /// The separable minimizer of (w/2)||a - a*||^2 + (mu/2)||a - c||^2 + sum_i Phi_i(a_i)
    /// over C2: one exact prox per axis at the weighted centre.
    fn separable(&self, w: T, mu: T) -> Vector3<T> {
        let gamma = T::one() / (w + mu);
        let m = (self.a_star * w + self.c * mu) * gamma;
        let [x, y, z] = &self.axes;
        Vector3::new(x.prox(m.x, gamma), y.prox(m.y, gamma), z.prox(m.z, gamma))
    }

    /// For fixed mu: minimize alpha ||a - a*|| + (mu/2)||a - c||^2 + sum Phi_i over C2 by
    /// bisection on t, the norm's variational parameter (w = alpha / t): ||a(t) - a*|| <= t
    /// means t >= t*. Returns the last evaluated point and the evaluation count.
    fn solve_for_multiplier(&self, config: &NavConfig<T>, mu: T) -> (Vector3<T>, u32) {
        let (lo2, hi2) = self.c2_box();
        // ||a - a*|| over C2 lies between the distance to C2 and the farthest corner.
        let mut t_lo = (clip(&self.a_star, &lo2, &hi2) - self.a_star).norm();
        let mut t_hi = Vector3::from_fn(|i, _| self.a_star[i].abs() + hi2[i]).norm();
        let width = (t_hi - t_lo) * config.tolerance;
        let half = T::lit(0.5);
        let mut a = self.separable(self.alpha / t_hi, mu);
        let mut evals = 1;
        for _ in 0..config.max_iterations {
            let t = (t_lo + t_hi) * half;
            if t <= t_lo || t >= t_hi || t_hi - t_lo <= width {
                break;
            }
            a = self.separable(self.alpha / t, mu);
            evals += 1;
            if (a - self.a_star).norm_squared() <= t * t {
                t_hi = t;
            } else {
                t_lo = t;
            }
        }
        (a, evals)
    }

    /// The fallback over C2 ∩ C1 (non-empty: `brake` = clip(c) is in it).
    fn solve_penalized(&self, config: &NavConfig<T>, brake: &Vector3<T>) -> (Vector3<T>, u32) {
        let (a0, mut evals) = self.solve_for_multiplier(config, T::zero());
        if (a0 - self.c).norm_squared() <= self.r2 {
            return (a0, evals);
        }
        // Bracket mu* between an infeasible mu_lo (initially 0) and a feasible mu_hi, starting
        // at alpha / r (the multiplier that balances the norm term's gradient, length alpha, on
        // the sphere) and stepping by factors of 16; then bisect geometrically. Beyond
        // [scale 1e-12, scale 1e12] the ends are accepted as they are (the feasible end is then
        // within 1e-12 of a(0), or the braking point clip(c) is optimal to that order).
        let scale = self.alpha / self.r2.sqrt();
        let (floor, ceiling, grow) = (scale * T::lit(1e-12), scale * T::lit(1e12), T::lit(16.0));
        // Stop once the feasible end is within `tolerance` (relative) of the sphere: the
        // objective is then within mu* tolerance r^2 / 2 of the optimum.
        let slack = self.r2 * config.tolerance;
        let mut mu_lo = T::zero();
        let mut mu_hi: Option<T> = None;
        let mut best = *brake;
        for _ in 0..config.max_iterations {
            let mu = match mu_hi {
                None if mu_lo == T::zero() => scale,
                None if mu_lo >= ceiling => break,
                None => mu_lo * grow,
                Some(hi) if mu_lo == T::zero() => {
                    if hi <= floor {
                        break;
                    }
                    hi / grow
                }
                Some(hi) => {
                    let mu = (mu_lo * hi).sqrt();
                    if hi <= mu_lo * (T::one() + config.tolerance) || mu <= mu_lo || mu >= hi {
                        break;
                    }
                    mu
                }
            };
            let (a, e) = self.solve_for_multiplier(config, mu);
            evals += e;
            let g = (a - self.c).norm_squared();
            if g <= self.r2 {
                mu_hi = Some(mu);
                best = a;
                if self.r2 - g <= slack {
                    break;
                }
            } else {
                mu_lo = mu;
            }
        }
        (best, evals)
    }
}

/// Exact Euclidean projection of `target` onto box [lo, hi] ∩ ball ||a - c||^2 <= r2 (both
/// non-empty and intersecting). Returns the point and the number of evaluations of
/// g(tau) = ||clip(c + tau d) - c||^2, d = target - c (at most 7).
fn project_box_ball<T: Real>(
    target: &Vector3<T>,
    lo: &Vector3<T>,
    hi: &Vector3<T>,
    c: &Vector3<T>,
    r2: T,
) -> (Vector3<T>, u32) {
    let d = target - c;
    let point = |tau: T| clip(&(c + d * tau), lo, hi);
    let g = |tau: T| (point(tau) - c).norm_squared();
    let mut evals = 1;
    if g(T::one()) <= r2 {
        return (point(T::one()), evals);
    }
    // g is nondecreasing on [0, 1] with g(0) <= r2 < g(1). Bracket the root between the
    // largest breakpoint with g <= r2 and the smallest with g > r2: no breakpoint lies between.
    let (mut t_a, mut t_b) = (T::zero(), T::one());
    for i in 0..3 {
        if d[i] == T::zero() {
            continue;
        }
        for face in [lo[i], hi[i]] {
            let tau = (face - c[i]) / d[i];
            if tau > t_a && tau < t_b {
                evals += 1;
                if g(tau) <= r2 {
                    t_a = tau;
                } else {
                    t_b = tau;
                }
            }
        }
    }
    // On (t_a, t_b) each coordinate is either clipped (constant) or free (= c_i + tau d_i):
    // g(tau) = k + tau^2 dd.
    let half = T::lit(0.5);
    let mid = point((t_a + t_b) * half);
    let mut k = T::zero();
    let mut dd = T::zero();
    for i in 0..3 {
        if mid[i] > lo[i] && mid[i] < hi[i] {
            dd += d[i] * d[i];
        } else {
            let e = mid[i] - c[i];
            k += e * e;
        }
    }
    let tau = if dd > T::zero() && r2 > k {
        ((r2 - k) / dd).sqrt().max(t_a).min(t_b)
    } else {
        t_a
    };
    (point(tau), evals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn still(q: Vector3<f64>) -> OwnState<f64> {
        OwnState {
            q,
            v: Vector3::zeros(),
        }
    }

    fn far_eve() -> [Vector3<f64>; L_MAX] {
        [Vector3::new(-1e4, -1e4, 75.0); L_MAX]
    }

    fn nav(l: usize) -> Navigator<f64> {
        Navigator::new(NavConfig::paper().with_look_ahead(l)).unwrap()
    }

    fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) {
        assert!((a - b).amax() <= tol, "{a:?} vs {b:?}");
    }

    #[test]
    fn already_at_the_destination_stays() {
        let p = Params::<f64>::table_i();
        let own = still(Vector3::new(250.0, 250.0, 75.0));
        let plan = nav(5).plan(&p, &own, &own.q, &far_eve()).unwrap();
        assert!(plan.feasible);
        close(&plan.acceleration, &Vector3::zeros(), 0.0);
        assert_eq!(plan.objective, 0.0);
        assert_eq!(plan.iterations, 1);
    }

    #[test]
    fn at_the_destination_with_speed_brakes_at_the_limit() {
        // a* = 2 (q - q - v) = (-20, 0, 0) -> clipped to -A_x = -4; ||v + a|| = 6 <= 30.
        let p = Params::<f64>::table_i();
        let own = OwnState {
            q: Vector3::new(250.0, 250.0, 75.0),
            v: Vector3::new(10.0, 0.0, 0.0),
        };
        let plan = nav(1).plan(&p, &own, &own.q, &far_eve()).unwrap();
        assert!(plan.feasible);
        close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 1e-12);
        close(&plan.position, &Vector3::new(258.0, 250.0, 75.0), 1e-12);
        assert!((plan.objective - 8.0).abs() < 1e-12);
    }

    #[test]
    fn at_full_speed_the_ball_stops_further_acceleration() {
        // v = V_max along x and the destination far ahead: C1 leaves a_x <= 0, so a = 0.
        let p = Params::<f64>::table_i();
        let own = OwnState {
            q: Vector3::new(100.0, 250.0, 75.0),
            v: Vector3::new(30.0, 0.0, 0.0),
        };
        let dest = Vector3::new(450.0, 250.0, 75.0);
        let plan = nav(1).plan(&p, &own, &dest, &far_eve()).unwrap();
        assert!(plan.feasible);
        close(&plan.acceleration, &Vector3::zeros(), 1e-12);
        assert!((plan.objective - 320.0).abs() < 1e-9);
    }

    #[test]
    fn at_a_wall_at_full_speed_brakes_and_pays_the_excursion() {
        // x = 490, v_x = 30 toward x_max = 500, L = 1: x[n] = 520 + a_x / 2 <= 500 needs
        // a_x <= -40: infeasible. The penalty slope omega_C3 c_0 = 5 exceeds the objective's
        // alpha = 0.5, so a = (-4, 0, 0): x[n] = 518, excursion 18 m, distance to (250, 250, 75)
        // 268 m, objective 268 + 10 * 18 = 448.
        let p = Params::<f64>::table_i();
        let own = OwnState {
            q: Vector3::new(490.0, 250.0, 75.0),
            v: Vector3::new(30.0, 0.0, 0.0),
        };
        let dest = Vector3::new(250.0, 250.0, 75.0);
        let plan = nav(1).plan(&p, &own, &dest, &far_eve()).unwrap();
        assert!(!plan.feasible);
        assert_eq!(plan.mode, NavMode::Penalized);
        close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 1e-9);
        assert!((plan.objective - 448.0).abs() < 1e-7, "{}", plan.objective);
        assert!((plan.violations.c3 - 18.0).abs() < 1e-8);
        assert_eq!(plan.violations.c1, 0.0);
        assert_eq!(plan.violations.c2, 0.0);
    }

    #[test]
    fn with_look_ahead_the_wall_is_seen_early() {
        // x = 400, v_x = 25, destination x = 490: a* = 2 (490 - 425) = 130. L = 5: coasting
        // reaches 525 at l = 4, x[n+4] = 525 + 12.5 a_x <= 500 needs a_x <= -2 (and l = 3 only
        // a_x <= 0): the plan brakes at -2. L = 1 only sees x[n] = 425 + a_x / 2 <= 500 and
        // accelerates at A_x = 4 (||v_b[n]|| = 29 <= 30).
        let p = Params::<f64>::table_i();
        let own = OwnState {
            q: Vector3::new(400.0, 250.0, 75.0),
            v: Vector3::new(25.0, 0.0, 0.0),
        };
        let dest = Vector3::new(490.0, 250.0, 75.0);
        let plan = nav(5).plan(&p, &own, &dest, &far_eve()).unwrap();
        assert!(plan.feasible);
        close(&plan.acceleration, &Vector3::new(-2.0, 0.0, 0.0), 1e-12);
        let l1 = nav(1).plan(&p, &own, &dest, &far_eve()).unwrap();
        assert!(l1.feasible);
        close(&l1.acceleration, &Vector3::new(4.0, 0.0, 0.0), 1e-12);
    }

    #[test]
    fn e_uav_five_metres_ahead_is_penalized() {
        // E-UAV static 5 m ahead in x, I-UAV at rest, destination = own position (a* = 0).
        // C4 restriction: axis x, sign -: x[n] <= 245 needs a_x <= -10 < -A_x: infeasible.
        // Fallback: slope omega_C4 c_0 = 50 > alpha: a = (-4, 0, 0), x[n] = 248, separation 7,
        // objective 0.5 * 4 + 100 * 3 = 302.
        let p = Params::<f64>::table_i();
        let own = still(Vector3::new(250.0, 250.0, 75.0));
        let eve = [Vector3::new(255.0, 250.0, 75.0); L_MAX];
        let plan = nav(1).plan(&p, &own, &own.q, &eve).unwrap();
        assert_eq!(plan.mode, NavMode::Penalized);
        close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 1e-9);
        assert!((plan.objective - 302.0).abs() < 1e-7, "{}", plan.objective);
        assert!((plan.violations.c4 - 3.0).abs() < 1e-9);
    }

    #[test]
    fn e_uav_ahead_beyond_reach_of_the_restriction_is_avoided() {
        // E-UAV 12 m ahead, static; destination on it (a* = 2 * 12 = 24). The C4 restriction
        // (axis x, sign -) asks x[n+l] <= 252: a_x <= 2 / c_l for c_l = 0.5, 2, 4.5 (L = 3),
        // so a = (4/9, 0, 0), feasible.
        let p = Params::<f64>::table_i();
        let own = still(Vector3::new(250.0, 250.0, 75.0));
        let eve = [Vector3::new(262.0, 250.0, 75.0); L_MAX];
        let plan = nav(3).plan(&p, &own, &eve[0], &eve).unwrap();
        assert!(plan.feasible);
        close(
            &plan.acceleration,
            &Vector3::new(4.0 / 9.0, 0.0, 0.0),
            1e-12,
        );
        assert!(plan.violations.c4 <= 0.0);
    }

    #[test]
    fn overspeed_beyond_braking_authority_brakes() {
        let p = Params::<f64>::table_i();
        let own = OwnState {
            q: Vector3::new(250.0, 250.0, 75.0),
            v: Vector3::new(40.0, 0.0, 0.0),
        };
        let plan = nav(1).plan(&p, &own, &own.q, &far_eve()).unwrap();
        assert_eq!(plan.mode, NavMode::Braking);
        close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 0.0);
        assert!((plan.violations.c1 - 6.0).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let p = Params::<f64>::table_i();
        let own = still(Vector3::new(250.0, 250.0, 75.0));
        let mut bad = own;
        bad.v.y = f64::NAN;
        assert_eq!(
            nav(1).plan(&p, &bad, &own.q, &far_eve()),
            Err(Error::NonFinite {
                what: "own velocity"
            })
        );
        assert!(matches!(
            nav(5).plan(&p, &own, &own.q, &far_eve()[..4]),
            Err(Error::InvalidParameter { field: "eve", .. })
        ));
        assert!(matches!(
            Navigator::new(NavConfig::<f64>::paper().with_look_ahead(9)),
            Err(Error::InvalidParameter {
                field: "look_ahead",
                ..
            })
        ));
        let mut c = NavConfig::<f32>::paper();
        c.omega_c4 = -1.0;
        assert!(matches!(
            Navigator::new(c),
            Err(Error::InvalidParameter {
                field: "omega_c4",
                ..
            })
        ));
    }

    fn random_case(rng: &mut ChaCha8Rng) -> (OwnState<f64>, Vector3<f64>, [Vector3<f64>; L_MAX]) {
        let p = Params::<f64>::table_i();
        let u = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| rng.gen_range(lo..hi);
        let q = Vector3::from_fn(|i, _| u(rng, p.q_min[i] - 5.0, p.q_max[i] + 5.0));
        let v = loop {
            let v = Vector3::from_fn(|_, _| u(rng, -30.0, 30.0));
            if v.norm() <= 30.0 {
                break v;
            }
        };
        let dest = Vector3::from_fn(|i, _| u(rng, p.q_min[i], p.q_max[i]));
        let qe = q + Vector3::from_fn(|_, _| u(rng, -25.0, 25.0));
        let ve = Vector3::from_fn(|_, _| u(rng, -10.0, 10.0));
        let eve = core::array::from_fn(|l| qe + ve * (l + 1) as f64);
        (OwnState { q, v }, dest, eve)
    }

    /// Brute force: the penalized objective never beats the solver at random points of
    /// C1 ∩ C2, nor at points near the solution (local optimality, hence global: convex).
    #[test]
    fn fallback_is_optimal_against_sampling() {
        let p = Params::<f64>::table_i();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut checked = 0;
        for case in 0..4000 {
            let (own, dest, eve) = random_case(&mut rng);
            let l = 1 + case % L_MAX;
            let n = nav(l);
            let plan = n.plan(&p, &own, &dest, &eve).unwrap();
            if plan.mode != NavMode::Penalized {
                continue;
            }
            checked += 1;
            let problem = Problem::new(&p, &own, &dest, &eve[..l], n.config()).unwrap();
            let f0 = problem.penalized_objective(&plan.acceleration);
            for k in 0..400 {
                let spread = if k < 200 { 1e-3 } else { 4.0 };
                let a = clip(
                    &(plan.acceleration + Vector3::from_fn(|_, _| rng.gen_range(-spread..spread))),
                    &-p.a_max,
                    &p.a_max,
                );
                if (own.v + a).norm() > p.v_max {
                    continue;
                }
                let f = problem.penalized_objective(&a);
                assert!(
                    f >= f0 - 1e-9 * f0.max(1.0),
                    "case {case}: {f} < {f0} at {a:?}"
                );
            }
        }
        assert!(checked > 300, "only {checked} fallback cases");
    }

    /// The strict solution satisfies the projection's variational inequality:
    /// (a* - a) . (b - a) <= 0 for feasible b.
    #[test]
    fn strict_solution_is_the_projection() {
        let p = Params::<f64>::table_i();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut checked = 0;
        for case in 0..4000 {
            let (own, dest, eve) = random_case(&mut rng);
            let l = 1 + case % L_MAX;
            let n = nav(l);
            let plan = n.plan(&p, &own, &dest, &eve).unwrap();
            if !plan.feasible {
                continue;
            }
            checked += 1;
            let problem = Problem::new(&p, &own, &dest, &eve[..l], n.config()).unwrap();
            let (lo, hi) = problem.strict_box();
            let a = plan.acceleration;
            for _ in 0..100 {
                let b = Vector3::from_fn(|i, _| rng.gen_range(lo[i]..=hi[i]));
                if (b - problem.c).norm_squared() > problem.r2 {
                    continue;
                }
                let vi = (problem.a_star - a).dot(&(b - a));
                assert!(
                    vi <= 1e-9 * (1.0 + problem.a_star.norm()),
                    "case {case}: {vi}"
                );
            }
            assert!(plan.violations.c3 <= 1e-9 && plan.violations.c4 <= 1e-9);
        }
        assert!(checked > 1000, "only {checked} feasible cases");
    }

    #[test]
    fn f32_agrees_with_f64() {
        let p = Params::<f64>::table_i();
        let p32 = p.cast::<f32>();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let c32 = |v: &Vector3<f64>| v.map(|x| x as f32);
        for case in 0..2000 {
            let (own, dest, eve) = random_case(&mut rng);
            let l = 1 + case % L_MAX;
            let plan = nav(l).plan(&p, &own, &dest, &eve).unwrap();
            let own32 = OwnState {
                q: c32(&own.q),
                v: c32(&own.v),
            };
            let eve32: [Vector3<f32>; L_MAX] = core::array::from_fn(|i| c32(&eve[i]));
            let n32 = Navigator::new(NavConfig::<f32>::paper().with_look_ahead(l)).unwrap();
            let plan32 = n32.plan(&p32, &own32, &c32(&dest), &eve32).unwrap();
            assert_eq!(plan.mode, plan32.mode, "case {case}");
            let rel = (plan32.objective as f64 - plan.objective).abs() / plan.objective.max(1.0);
            assert!(
                rel < 1e-4,
                "case {case}: objective {} vs {}: {plan32:?} {plan:?}",
                plan32.objective,
                plan.objective
            );
            if plan.feasible {
                let diff = (plan32.acceleration.map(f64::from) - plan.acceleration).amax();
                assert!(diff < 1e-2, "case {case}: {diff}");
            }
        }
    }
}
