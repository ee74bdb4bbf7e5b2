//! Robust masking of a schedule in the Gram domain: the rounds, the screen that rejects a
//! schedule before them, each masked user's mask size by the slope of its leakage certificate,
//! and the certificates in the 2 x 2 basis (q_i, v^) with the triangle bound that skips them.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::*;

/// Relative slack of the necessary condition [`Schedule::screen`].
pub(super) const SCREEN_SLACK: f64 = 1e-3;

/// What the screen ([`Schedule::screen`]) says of a schedule.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Screen {
    /// Every served user passes: the masking decides.
    Passes,
    /// This user (schedule position) alone fails.
    Rejects(usize),
    /// Two or more users fail.
    RejectsSeveral,
}

impl<T: Real> Schedule<T> {
    /// Robust leakage bound of user i with its mask plus `extra`, with the rounding allowance.
    /// In the orthonormal basis (q_i = c_i / |c_i|, v^) the beam is x = (sqrt(p_i), c), the AN
    /// beam (0, sqrt(p_e)) and e has the coordinates (eta1_i, eta2), so
    /// A = x x^H - gamma w_e w_e^H = [[p_i, sqrt(p_i) conj(c)], [.., |c|^2 - gamma p_e]] with
    /// det A = -gamma p_i p_e ([`worst_case_leakage`] in this basis).
    pub(super) fn leakage(&self, pre: &Prepared<T>, i: usize, p_e: T, extra: Complex<T>) -> T {
        self.leakage_point(pre, i, p_e, extra).value
    }

    /// [`Schedule::leakage`] with the certificate's maximiser in the basis (q_i, v^) (see
    /// [`Schedule::leakage_slope`]).
    pub(super) fn leakage_point(
        &self,
        pre: &Prepared<T>,
        i: usize,
        p_e: T,
        extra: Complex<T>,
    ) -> TrustRegion<T> {
        let c = self.mask[i] + extra;
        let (p, c2) = (self.p[i], c.norm_sqr());
        let a = Hermitian2 {
            b11: p,
            b12: c.conj() * Complex::new(self.sqrt_p[i], T::zero()),
            b22: c2 - pre.gamma_core * p_e,
            det: -pre.gamma_core * p * p_e,
        };
        let r = a.trust_region_argmax(self.eta1[i], self.eta2, pre.sigma);
        let scale = (p + c2 + pre.gamma_core * p_e) * pre.reach2;
        TrustRegion {
            value: r.value + T::lit(LEAKAGE_ROUNDING) * scale,
            maximiser: r.maximiser,
        }
    }

    /// An upper bound on [`Schedule::leakage`] with user i's mask, from the triangle
    /// inequality, O(1): over the ball z = eta + d, |x^H z| <= |x^H eta| + sigma |x| and
    /// |z_2| >= |eta2| - sigma, so |x^H z|^2 - gamma p_e |z_2|^2 <= (|x^H eta| + sigma |x|)^2 -
    /// gamma p_e max(0, |eta2| - sigma)^2; plus the same rounding allowance. Where it is within
    /// the limit the certificate is too (it is never below it), so the masking skips the
    /// certificate ([`quick_leakage`] in the vector basis).
    pub(super) fn leakage_quick(&self, pre: &Prepared<T>, i: usize, p_e: T) -> T {
        let c = self.mask[i];
        let (p, c2) = (self.p[i], c.norm_sqr());
        let x_eta = (self.eta1[i].scale(self.sqrt_p[i]) + c.conj() * self.eta2).norm_sqr();
        let g = pre.gamma_core * p_e;
        quick_leakage(
            (x_eta.root(), p + c2),
            (self.eta2.norm_sqr().root(), g),
            pre.sigma,
        ) + T::lit(LEAKAGE_ROUNDING) * (p + c2 + g) * pre.reach2
    }

    /// d/ds of user i's [`Schedule::leakage`] with the mask coefficient c + s phi at s = 0, from
    /// the maximiser z = `point` of its certificate at c (Danskin: the bound is a maximum of
    /// |x^H z|^2 - gamma p_e |z_2|^2 over the ball, x = (sqrt(p_i), c), so its derivative is that
    /// of the maximised term, 2 Re(conj(x^H z) conj(phi) z_2), plus the rounding allowance's
    /// LEAKAGE_ROUNDING (1 + sigma)^2 2 Re(conj(c) phi)).
    pub(super) fn leakage_slope(
        &self,
        pre: &Prepared<T>,
        i: usize,
        c: Complex<T>,
        maximiser: &Maximiser<T>,
        phi: Complex<T>,
    ) -> T {
        let [z1, z2] = maximiser.point();
        let xz = z1.scale(self.sqrt_p[i]) + c.conj() * z2;
        let two = T::lit(2.0);
        two * (xz.conj() * phi.conj() * z2).re
            + T::lit(LEAKAGE_ROUNDING) * pre.reach2 * two * (c.conj() * phi).re
    }

    /// Robust masking: up to [`MASK_ROUNDS`] rounds, each masking every user whose leakage
    /// fails ([`Schedule::mask_one`]); the AN power shrinks by the masks' power. `Some(p_e)`
    /// once every user passes. The worst-case leakage of a beam only grows as the AN power
    /// shrinks, so the schedule is rejected at once when a failing user's mask cannot improve
    /// it, or in the last masking round cannot make it pass (users are visited from the most
    /// correlated with the wiretap channel, the likeliest to fail).
    ///
    /// A user that passed in an earlier round with the same mask (or whose new mask's certificate
    /// passed at that round's AN power) is not certified again while
    /// its bound at that AN power p' plus gamma (p' - p_e) (1 + sigma)^2 stays within the limit:
    /// in the basis of [`Schedule::leakage`] the AN enters as -gamma p_e |z_2|^2 with
    /// |z_2| <= |eta2| + sigma <= 1 + sigma over the ball, and the rounding allowance falls with
    /// p_e, so that sum bounds its leakage at p_e (an upper bound, like the certificate).
    ///
    /// For a screened schedule: [`robust_schedule`] runs the screen ([`Schedule::screen`])
    /// first.
    pub(super) fn make_robust(&mut self, pre: &Prepared<T>) -> Option<T> {
        let zero = Complex::new(T::zero(), T::zero());
        // Per user: the bound and the AN power of its last passing certificate (`None`: none
        // since its mask last changed).
        let mut passed: [Option<(T, T)>; K_MAX] = [None; K_MAX];
        let loss = pre.gamma_core * pre.reach2;
        for round in 0..=MASK_ROUNDS {
            let p_e = self.an_power(pre);
            if !(p_e > T::zero()) {
                return None;
            }
            let mut all_pass = true;
            for i in (0..self.k).rev() {
                if let Some((bound, p_at)) = passed[i] {
                    if bound + loss * (p_at - p_e) <= pre.leak_limit {
                        continue;
                    }
                }
                // The triangle bound first: where it passes, so does the certificate.
                let quick = self.leakage_quick(pre, i, p_e);
                if quick <= pre.leak_limit {
                    passed[i] = Some((quick, p_e));
                    continue;
                }
                let at_zero = self.leakage_point(pre, i, p_e, zero);
                let leak = at_zero.value;
                if leak <= pre.leak_limit {
                    passed[i] = Some((leak, p_e));
                    continue;
                }
                passed[i] = None;
                all_pass = false;
                if round == MASK_ROUNDS {
                    return None;
                }
                let (d, after) = self.mask_one(pre, i, p_e, &at_zero)?;
                if round + 1 == MASK_ROUNDS && !(after <= pre.leak_limit) {
                    return None;
                }
                self.mask[i] += d;
                // `after` is the certificate of the new mask at this round's p_e (the same
                // mask + 0 in f32): where it passes, the next round skips the user as above
                // while the AN loss keeps it within the limit.
                if after <= pre.leak_limit {
                    passed[i] = Some((after, p_e));
                }
            }
            if all_pass {
                return Some(p_e);
            }
        }
        None
    }

    /// The screen: a necessary condition for [`Schedule::make_robust`] to succeed, O(1) per user. In the basis
    /// (q_i, v^) of [`Schedule::leakage`] take the perturbation d = (sigma_1 e^{i theta}, -t
    /// eta2 / |eta2|) with t^2 + sigma_1^2 = sigma^2: the leakage quadratic is
    /// |x^H z|^2 - gamma p_e |z_2|^2 with x^H z = a + sqrt(p_i) sigma_1 e^{i theta}, and for the
    /// theta that aligns the two terms it is at least p_i (sigma^2 - t^2) - gamma p_e
    /// (|eta2| - t)^2, whatever the mask. Its maximum over t, at t* = gamma p_e |eta2| / (p_i +
    /// gamma p_e) (if t* <= sigma; else t = 0), is p_i sigma^2 - p_i gamma p_e / (p_i + gamma p_e)
    /// |eta2|^2. Both fall as p_e grows, and masks only lower p_e below the unmasked AN power
    /// p_e0; [`Schedule::leakage`]'s rounding allowance is at least LEAKAGE_ROUNDING p_i
    /// (1 + sigma)^2. So if that floor exceeds the limit at p_e0 for some served user, no mask
    /// passes it and the schedule is rejected without a certificate (with a relative slack of
    /// [`SCREEN_SLACK`], so rounding never rejects a schedule the certificates would pass).
    ///
    /// Returns whom it rejects (the relief, `relief`, takes a schedule that one user fails).
    pub(super) fn screen(&self, pre: &Prepared<T>) -> Screen {
        let p_e0 = self.an_power(pre);
        let mut rejected = None;
        for i in 0..self.k {
            if self.screen_excess(pre, self.p[i], p_e0).is_some() {
                if rejected.is_some() {
                    return Screen::RejectsSeveral;
                }
                rejected = Some(i);
            }
        }
        rejected.map_or(Screen::Passes, Screen::Rejects)
    }

    /// Where the screen rejects a beam of power `p` at the AN power `p_e0`: its floor over the
    /// allowance (above 1); `None` where it passes (a NaN passes, as the certificates decide).
    pub(super) fn screen_excess(&self, pre: &Prepared<T>, p: T, p_e0: T) -> Option<T> {
        let (floor, an) = self.leakage_floor(pre, p, p_e0);
        let allowed = (pre.leak_limit + an) * (T::one() + T::lit(SCREEN_SLACK));
        (floor > allowed).then(|| floor / allowed)
    }

    /// The lower bound of the screen on the [`Schedule::leakage`] of a beam of power `p`, for
    /// every mask and every AN power up to `p_e0`, as (floor, an): the bound is floor - an.
    pub(super) fn leakage_floor(&self, pre: &Prepared<T>, p: T, p_e0: T) -> (T, T) {
        let g = pre.gamma_core * p_e0;
        let e2 = self.eta2.norm_sqr();
        let t = g * e2.root() / (p + g);
        let an = if t <= pre.sigma { p * g / (p + g) } else { g } * e2;
        let floor = p * (pre.sigma * pre.sigma + T::lit(LEAKAGE_ROUNDING) * pre.reach2);
        (floor, an)
    }

    /// The mask increment d for user i (beam x = w_i + m_i v^, leakage bound `leak`, its
    /// certificate's maximiser `point`) that minimises its leakage bound over x + d v^, with d
    /// along the phase that cancels the beam's component along e and |d| = s in [0, s_max],
    /// s_max = 1.5 sqrt(gamma p_e) (beyond that the added AN alone would leak more than gamma
    /// allows). AN along the beam masks it against every perturbation of the wiretap channel;
    /// v^ is orthogonal to every served channel, so no user's signal or interference changes,
    /// only the power. Returns the increment and the leakage bound with it, `None` if nothing
    /// improves on `leak`.
    ///
    /// The bound is convex in s (a maximum over the ball of |a + s b|^2 - c terms, plus the
    /// allowance's |m + s phi|^2), so its slope ([`Schedule::leakage_slope`]) decides: at s = 0
    /// a slope >= 0 means no s improves (no certificate spent); else a safeguarded secant on
    /// the slope, from 1.5 times the size that cancels the nominal component (measured: the
    /// minimum lies at 1.1-3.7 times it), at most [`MASK_EVALS`] certificates. Where a
    /// certificate has no unique maximiser (the hard case) the rest is a golden section of
    /// [`GOLDEN_STEPS`] steps over the bracket left.
    pub(super) fn mask_one(
        &self,
        pre: &Prepared<T>,
        i: usize,
        p_e: T,
        at_zero: &TrustRegion<T>,
    ) -> Option<(Complex<T>, T)> {
        let zero = T::zero();
        let leak = at_zero.value;
        // e^H x and e^H v^: the phase that cancels x's component along e, and its size.
        let ex = (self.eta1[i] * Complex::new(self.sqrt_p[i], zero)
            + self.mask[i].conj() * self.eta2)
            .conj();
        let cancel = -(ex * self.eta2);
        let phi0 = if cancel.norm_sqr() > zero {
            cancel.unscale(cancel.norm_sqr().root())
        } else {
            Complex::new(T::one(), zero)
        };
        let s_max = T::lit(1.5) * (pre.gamma_core * p_e).root();
        let coef = |s: T| phi0 * Complex::new(s, zero);
        let golden = |lo: T, hi: T| {
            golden_section(|x| self.leakage(pre, i, p_e, coef(x)), lo, hi, GOLDEN_STEPS)
        };
        let m = self.mask[i];
        let Some(p0) = &at_zero.maximiser else {
            let (s, best) = golden(zero, s_max);
            return (best < leak).then(|| (coef(s), best));
        };
        let d0 = self.leakage_slope(pre, i, m, p0, phi0);
        if !(d0 < zero) {
            return None;
        }
        let e2 = self.eta2.norm_sqr();
        let s_cancel = if e2 > zero {
            ex.norm_sqr().root() / e2.root()
        } else {
            zero
        };
        let mut s = T::lit(1.5) * s_cancel;
        if !(s > zero && s < s_max) {
            s = s_max * T::lit(0.5);
        }
        // [lo, hi]: slope < 0 at lo, >= 0 at hi (`None`: not yet seen; hi = s_max), each as
        // (s, bound, slope).
        let mut lo = (zero, leak, d0);
        let mut hi: Option<(T, T, T)> = None;
        let (mut best_s, mut best) = (zero, leak);
        let tol = T::lit(MASK_TOLERANCE) * s_max;
        for _ in 0..MASK_EVALS {
            let r = self.leakage_point(pre, i, p_e, coef(s));
            if r.value < best {
                (best_s, best) = (s, r.value);
            }
            let Some(point) = &r.maximiser else {
                let (gs, gv) = golden(lo.0, hi.map_or(s_max, |h| h.0));
                if gv < best {
                    (best_s, best) = (gs, gv);
                }
                break;
            };
            let d = self.leakage_slope(pre, i, m + coef(s), point, phi0);
            let left = d < zero;
            if left {
                lo = (s, r.value, d);
            } else {
                hi = Some((s, r.value, d));
            }
            if left && s >= s_max {
                break;
            }
            // Without a right end: the slope's root extrapolated from 0 and lo (it rises), at
            // most s_max. With one: where the tangents at both ends meet (exact where the bound
            // is two linear pieces, as it is near a change of the worst perturbation; inside
            // the bracket by convexity), kept off the ends by 1 % of the bracket.
            let next = match hi {
                None => {
                    let x = lo.0 - lo.2 * lo.0 / (lo.2 - d0);
                    if lo.2 > d0 && x < s_max {
                        x
                    } else {
                        s_max
                    }
                }
                Some(h) => {
                    let width = h.0 - lo.0;
                    if !(width > tol) {
                        break;
                    }
                    let x = (h.1 - lo.1 + lo.2 * lo.0 - h.2 * h.0) / (lo.2 - h.2);
                    let guard = width * T::lit(0.01);
                    if !(x > lo.0 + guard) {
                        lo.0 + guard
                    } else if !(x < h.0 - guard) {
                        h.0 - guard
                    } else {
                        x
                    }
                }
            };
            if !((next - s).abs() > tol) {
                break;
            }
            s = next;
        }
        (best < leak).then(|| (coef(best_s), best))
    }
}

/// Golden-section minimisation of `f` over [lo, hi] (`steps` + 2 evaluations): the best point
/// found and its value.
pub(super) fn golden_section<T: Real>(f: impl Fn(T) -> T, lo: T, hi: T, steps: usize) -> (T, T) {
    let r = T::lit(0.618_033_988_749_894_8);
    let (mut a, mut b) = (lo, hi);
    let mut x1 = b - r * (b - a);
    let mut x2 = a + r * (b - a);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..steps {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - r * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + r * (b - a);
            f2 = f(x2);
        }
    }
    if f1 <= f2 {
        (x1, f1)
    } else {
        (x2, f2)
    }
}

/// The triangle-inequality bound on max over |d| <= sigma of |x^H (e + d)|^2 - g |v^^H (e + d)|^2
/// for a beam with |x^H e| = `x_e`, |x|^2 = `x2` and an AN beam of power g along the unit v^
/// with |v^^H e| = `v_e`: (x_e + sigma |x|)^2 - g max(0, v_e - sigma)^2, never below the
/// trust-region bound ([`worst_case_leakage`]), an upper bound for O(1).
pub(super) fn quick_leakage<T: Real>((x_e, x2): (T, T), (v_e, g): (T, T), sigma: T) -> T {
    let reach = x_e + sigma * x2.root();
    let floor = v_e - sigma;
    let floor = floor.at_least(T::zero());
    reach * reach - g * floor * floor
}
