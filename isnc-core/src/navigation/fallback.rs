//! The penalized fallback (eq. NavProblemFormulationIII) over C1 ∩ C2: two nested bracketed
//! root searches on monotone scalar conditions with an exact separable inner step (module docs
//! of [`super`]), within a fixed budget of separable evaluations
//! ([`super::NavConfig::max_iterations`], default 100).
//!
//! Each search keeps a bracket [lo, hi] of its root and steps by false position with the
//! Illinois modification (the retained end's value is halved when the same end is kept twice,
//! which restores superlinear convergence), falling back to bisection when the secant point
//! leaves the bracket. Measured by `isnc check navigation` (20 000 states): see
//! [`super::NavPlan::iterations`].

use super::problem::{clip, Problem};
use super::NavConfig;
use crate::Real;
use nalgebra::Vector3;

/// A bracketed root search of a nonincreasing function f on [lo, hi] with f(lo) > 0 >= f(hi)
/// (values `None` until evaluated): false position with the Illinois modification, bisection
/// when the secant point is not strictly inside the bracket or an end is unevaluated.
struct Bracket<T> {
    lo: T,
    f_lo: Option<T>,
    hi: T,
    f_hi: Option<T>,
    /// Which end was replaced last (true = lo), for the Illinois halving.
    last_lo: Option<bool>,
}

impl<T: Real> Bracket<T> {
    fn next(&self) -> T {
        let mid = (self.lo + self.hi) * T::lit(0.5);
        match (self.f_lo, self.f_hi) {
            (Some(a), Some(b)) if a > b => {
                let t = self.lo + (self.hi - self.lo) * a / (a - b);
                if t > self.lo && t < self.hi {
                    t
                } else {
                    mid
                }
            }
            _ => mid,
        }
    }

    fn record(&mut self, t: T, f: T) {
        let half = T::lit(0.5);
        if f > T::zero() {
            self.lo = t;
            self.f_lo = Some(f);
            if self.last_lo == Some(true) {
                self.f_hi = self.f_hi.map(|v| v * half);
            }
            self.last_lo = Some(true);
        } else {
            self.hi = t;
            self.f_hi = Some(f);
            if self.last_lo == Some(false) {
                self.f_lo = self.f_lo.map(|v| v * half);
            }
            self.last_lo = Some(false);
        }
    }
}

/// The inner search's share of the budget per multiplier.
const INNER_CAP: u32 = 12;

impl<T: Real> Problem<T> {
    /// F(a) = alpha ||a - a*|| + sum_i Phi_i(a_i), the fallback's objective (m).
    pub(super) fn penalized_objective(&self, a: &Vector3<T>) -> T {
        let [x, y, z] = &self.axes;
        self.alpha * (a - self.a_star).norm_squared().root()
            + x.penalty(a.x)
            + y.penalty(a.y)
            + z.penalty(a.z)
    }

    /// The box C2.
    pub(super) fn c2_box(&self) -> (Vector3<T>, Vector3<T>) {
        let [x, y, z] = &self.axes;
        let hi = Vector3::new(x.a_max, y.a_max, z.a_max);
        (-hi, hi)
    }

    /// The separable minimizer of (w/2)||a - a*||^2 + (mu/2)||a - c||^2 + sum_i Phi_i(a_i)
    /// over C2 (one exact prox per axis at the weighted centre) and its piece: with
    /// w = alpha / t, a free coordinate is a_i - a*_i = t b_i / (alpha + mu t),
    /// b_i = mu (c_i - a*_i) - slope_i, a pinned one (kink or C2 bound) a fixed d_i; returns
    /// (a, B = sum_free b_i^2, D = sum_pinned d_i^2).
    fn separable(&self, w: T, mu: T) -> (Vector3<T>, T, T) {
        let gamma = T::one() / (w + mu);
        let m = (self.a_star * w + self.c * mu) * gamma;
        let mut a = Vector3::zeros();
        let (mut b2, mut d2) = (T::zero(), T::zero());
        for (i, axis) in self.axes.iter().enumerate() {
            let (x, branch) = axis.prox(m[i], gamma);
            a[i] = x;
            match branch {
                Some(slope) => {
                    let b = mu * (self.c[i] - self.a_star[i]) - slope;
                    b2 += b * b;
                }
                None => {
                    let d = x - self.a_star[i];
                    d2 += d * d;
                }
            }
        }
        (a, b2, d2)
    }

    /// The root of psi(t) = B / (alpha + mu t)^2 + D / t^2 - 1 (strictly decreasing for t > 0
    /// when B + D > 0): the t where ||a(t) - a*|| = t on the piece of the last evaluation.
    /// mu = 0: t = sqrt(D / (1 - B / alpha^2)) (none if B >= alpha^2); mu > 0: at most 8
    /// Newton steps from `t0` (psi is convex, so from the left of the root they increase
    /// monotonically to it; a step from the right lands left of it).
    fn piece_root(&self, mu: T, b2: T, d2: T, t0: T) -> Option<T> {
        let alpha = self.alpha;
        if mu == T::zero() {
            let den = T::one() - b2 / (alpha * alpha);
            return (den > T::zero() && d2 > T::zero()).then(|| (d2 / den).root());
        }
        if d2 == T::zero() {
            // B / (alpha + mu t)^2 = 1: t = (sqrt(B) - alpha) / mu.
            let t = (b2.root() - alpha) / mu;
            return (t > T::zero()).then_some(t);
        }
        let mut t = t0;
        for _ in 0..8 {
            let u = alpha + mu * t;
            let psi = b2 / (u * u) + d2 / (t * t) - T::one();
            let dpsi = -T::lit(2.0) * (b2 * mu / (u * u * u) + d2 / (t * t * t));
            if dpsi >= T::zero() {
                return None;
            }
            let next = t - psi / dpsi;
            if !next.is_finite() || next <= T::zero() {
                // Overshot to t <= 0 (or overflowed): restart from half the current point.
                t *= T::lit(0.5);
                continue;
            }
            if (next - t).abs() <= t * T::default_epsilon() {
                return Some(next);
            }
            t = next;
        }
        Some(t)
    }

    /// For fixed mu: minimize alpha ||a - a*|| + (mu/2)||a - c||^2 + sum Phi_i over C2 by a
    /// root search on t, the norm's variational parameter (w = alpha / t): h(t) =
    /// ||a(t) - a*|| / t - 1 is nonincreasing with its root at t*. Each step evaluates a(t)
    /// at the root of the current piece's equation ([`Problem::piece_root`]) when that lies
    /// strictly inside the bracket, else at the bracket's midpoint: once the point and the root
    /// share a piece the root is exact. Stops when |h| <= `tolerance`, the bracket is
    /// `tolerance` of its initial width, or after `cap` evaluations (>= 1). Returns the last
    /// evaluated point and the evaluation count.
    fn solve_for_multiplier(&self, config: &NavConfig<T>, mu: T, cap: u32) -> (Vector3<T>, u32) {
        let (lo2, hi2) = self.c2_box();
        // ||a - a*|| over C2 lies between the distance to C2 and the farthest corner.
        let mut t_lo = (clip(&self.a_star, &lo2, &hi2) - self.a_star)
            .norm_squared()
            .root();
        let mut t_hi = Vector3::from_fn(|i, _| self.a_star[i].abs() + hi2[i])
            .norm_squared()
            .root();
        let width = (t_hi - t_lo) * config.tolerance();
        let (mut a, mut b2, mut d2) = self.separable(self.alpha / t_hi, mu);
        let mut t = t_hi;
        let mut evals = 1;
        let mut lo_tried = false;
        // Bound: one separable evaluation per pass, at most `cap` (<= INNER_CAP) in all.
        while evals < cap {
            let mid = (t_lo + t_hi) * T::lit(0.5);
            let next = match self.piece_root(mu, b2, d2, t) {
                Some(r) if r > t_lo && r < t_hi => r,
                // The piece's root at or below the bracket: try its end t_lo itself, where
                // h >= 0 always (||a - a*|| >= dist(a*, C2) on C2), so h(t_lo) ~ 0 is the root.
                Some(r) if r <= t_lo && t_lo > T::zero() && !lo_tried => {
                    lo_tried = true;
                    t_lo
                }
                _ => mid,
            };
            let at_lo = lo_tried && next == t_lo;
            if (!at_lo && (next <= t_lo || next >= t_hi)) || t_hi - t_lo <= width {
                break;
            }
            t = next;
            (a, b2, d2) = self.separable(self.alpha / t, mu);
            evals += 1;
            let h = (a - self.a_star).norm_squared().root() / t - T::one();
            if h.abs() <= config.tolerance() {
                break;
            }
            if at_lo {
                continue;
            }
            if h > T::zero() {
                t_lo = t;
            } else {
                t_hi = t;
            }
        }
        (a, evals)
    }

    /// The fallback over C2 ∩ C1 (non-empty: `brake` = clip(c) is in it), within `budget`
    /// (>= 1) separable evaluations in all (what the plan's [`super::NavConfig::max_iterations`]
    /// leaves after the strict search, see `solve` in [`super`]). The returned point is always
    /// in C1 ∩ C2 (the feasible end of the multiplier's bracket, or `brake`).
    pub(super) fn solve_penalized(
        &self,
        config: &NavConfig<T>,
        budget: u32,
        brake: &Vector3<T>,
    ) -> (Vector3<T>, u32) {
        let budget = budget.max(1);
        let (a0, mut evals) = self.solve_for_multiplier(config, T::zero(), budget.min(INNER_CAP));
        if (a0 - self.c).norm_squared() <= self.r2 {
            return (a0, evals);
        }
        // Bracket mu* between an infeasible mu_lo (initially 0) and a feasible mu_hi: from
        // alpha / r (the multiplier that balances the norm term's gradient, length alpha, on the
        // sphere) upward by factors of 16 until feasible, at most up to scale 1e12 (beyond, the
        // braking point clip(c) is optimal to that order). Then search
        // g(mu) = ||a(mu) - c||^2 - r^2 (nonincreasing) on the bracket by false position.
        let scale = self.alpha / self.r2.root();
        let (ceiling, grow) = (scale * T::lit(1e12), T::lit(16.0));
        // Stop once the feasible end is within `tolerance` (relative) of the sphere: the
        // objective is then within mu* tolerance r^2 / 2 of the optimum.
        let slack = self.r2 * config.tolerance();
        let mut br = Bracket {
            lo: T::zero(),
            f_lo: Some((a0 - self.c).norm_squared() - self.r2),
            hi: T::zero(),
            f_hi: None,
            last_lo: None,
        };
        let mut best = *brake;
        // Bound: every pass runs solve_for_multiplier, which evaluates at least once and at most
        // `budget - evals` times, so at most `budget` evaluations in all, the first
        // multiplier's included.
        while evals < budget {
            let mu = if br.f_hi.is_none() {
                if br.lo >= ceiling {
                    break;
                }
                if br.lo == T::zero() {
                    scale
                } else {
                    br.lo * grow
                }
            } else {
                let mu = br.next();
                if br.hi <= br.lo * (T::one() + config.tolerance()) || mu <= br.lo || mu >= br.hi {
                    break;
                }
                mu
            };
            let (a, e) = self.solve_for_multiplier(config, mu, (budget - evals).min(INNER_CAP));
            evals += e;
            let g = (a - self.c).norm_squared() - self.r2;
            if g <= T::zero() {
                best = a;
                if -g <= slack {
                    break;
                }
            }
            if br.f_hi.is_none() {
                if g <= T::zero() {
                    br.hi = mu;
                    br.f_hi = Some(g);
                } else {
                    br.lo = mu;
                    br.f_lo = Some(g);
                }
            } else {
                br.record(mu, g);
            }
        }
        (best, evals)
    }
}
