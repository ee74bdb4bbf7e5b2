//! Robust zero forcing in the Gram domain: one Cholesky factorisation of the users' Gram matrix
//! serves every schedule; masking and certificates in 2 x 2 bases.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The triangular factorisations read most clearly with row and column indices.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::array::{add_conj_mul, add_mul, dotc_many, dotc_n, entries, entries_mut, sub_mul};
use crate::params::M_TX;

/// Smallest Cholesky pivot L_ii of the users' Gram matrix a schedule may have: below it the
/// zero-forcing beams are numerically meaningless (their power grows as 1 / L_ii^2).
pub(super) const PIVOT_MIN: f64 = 1e-3;
/// Smallest fraction |(I - P_U) a|^2 / |a|^2 of the steering vector left for the AN.
pub(super) const NULL_SPACE_MIN: f64 = 1e-6;
/// Relative slack of the necessary condition [`Schedule::may_pass`].
pub(super) const SCREEN_SLACK: f64 = 1e-3;

/// x s over the slices (nalgebra's element-wise operations are as slow as its iterators there).
pub(super) fn scaled<T: Real>(x: &Steering<T>, s: T) -> Steering<T> {
    let mut y = *x;
    for a in y.as_mut_slice() {
        *a = Complex::new(a.re * s, a.im * s);
    }
    y
}

/// y += x c over the slices: [`axpy_n`] of one term.
pub(super) fn axpy<T: Real>(y: &mut Steering<T>, x: &Steering<T>, c: Complex<T>) {
    axpy_n(y, [x], [c]);
}

/// y += x_0 c_0 + ... + x_{N-1} c_{N-1} in one pass over y, each entry of y loaded and stored
/// once for all N terms. Per
/// entry the terms are added in order ([`add_mul`]), as by N calls of [`axpy`]: the same result
/// to the bit.
#[inline]
pub(super) fn axpy_n<T: Real, const N: usize>(
    y: &mut Steering<T>,
    xs: [&Steering<T>; N],
    cs: [Complex<T>; N],
) {
    let (y, xs) = (entries_mut(y), xs.map(entries));
    for i in 0..M_TX {
        let mut acc = y[i];
        for j in 0..N {
            acc = add_mul(acc, xs[j][i], cs[j]);
        }
        y[i] = acc;
    }
}

/// [`axpy_n`] over any number of terms (four per pass over y, the rest one by one, in order):
/// y += sum_j `xs[j]` `cs[j]` over the shorter of the two.
pub(super) fn axpy_many<T: Real>(y: &mut Steering<T>, xs: &[&Steering<T>], cs: &[Complex<T>]) {
    let n = xs.len().min(cs.len());
    let (xs, cs) = (xs.get(..n).unwrap_or(&[]), cs.get(..n).unwrap_or(&[]));
    let (mut xs4, mut cs4) = (xs.chunks_exact(4), cs.chunks_exact(4));
    for (x, c) in (&mut xs4).zip(&mut cs4) {
        if let ([x0, x1, x2, x3], [c0, c1, c2, c3]) = (x, c) {
            axpy_n(y, [x0, x1, x2, x3], [*c0, *c1, *c2, *c3]);
        }
    }
    for (x, c) in xs4.remainder().iter().zip(cs4.remainder()) {
        axpy(y, x, *c);
    }
}

/// The schedules in the Gram domain. With U = [u_0 .. u_{K-1}] the unit user directions in
/// correlation order, the schedule of K~ users uses the first K~ columns U_K~, so its Gram matrix
/// G_K~ = U_K~^H U_K~ is the leading block of G = U^H U = L L^H, its Cholesky factor is the
/// leading block of L and G_K~^{-1} = M_K~^H M_K~ with M = L^{-1} (lower triangular, its leading
/// blocks are the inverses of L's). One factorisation serves every schedule:
///
/// * zero forcing: c_i = U G^{-1} e_i has u_j^H c_i = delta_ij and |c_i|^2 = (G^{-1})_ii =
///   sum_{l = i}^{K~-1} |M_li|^2;
/// * the AN direction v = (I - P_U) a has |v|^2 = |a|^2 - |y_{<K~}|^2 with y = M U^H a;
/// * the wiretap direction e enters through x = M U^H e: c_i^H e = (M^H x)_i over the prefix and
///   v^H e = conj(a^H e - y^H x).
pub(super) struct Factor<T: Real> {
    /// M = L^{-1}, row-major, lower triangle.
    pub(super) m: [[Complex<T>; K_MAX]; K_MAX],
    /// x = M U^H e.
    pub(super) x: [Complex<T>; K_MAX],
    /// y = M U^H a.
    pub(super) y: [Complex<T>; K_MAX],
    /// |a|^2.
    pub(super) a2: T,
    /// a^H e.
    pub(super) ae: Complex<T>,
    /// Schedules 0..=valid have every pivot L_ii > PIVOT_MIN.
    pub(super) valid: usize,
}

impl<T: Real> Factor<T> {
    /// Factors the first `k` users in correlation order `order` (unit directions u_i =
    /// h_{order_i} inv_i), with z = U^H e given (the correlations computed it).
    #[inline(never)]
    pub(super) fn build(
        &mut self,
        (h, order, inv): (&[Steering<T>; K_MAX], &[usize; K_MAX], &[T; K_MAX]),
        k: usize,
        e: &Steering<T>,
        z: &[Complex<T>; K_MAX],
        a: &Steering<T>,
    ) {
        let zero = Complex::new(T::zero(), T::zero());
        let mut l = [[zero; K_MAX]; K_MAX];
        // The users' channels in correlation order, then a; row r's inner products with them.
        let mut hs = [a; K_MAX + 1];
        for (hc, o) in hs.iter_mut().zip(order.iter()) {
            // `order` is a permutation of 0..K_MAX: the fallback is never taken.
            *hc = h.get(*o).unwrap_or(a);
        }
        let mut g = [zero; K_MAX + 1];
        let f = self;
        f.a2 = dotc(a, a).re;
        f.ae = dotc(a, e);
        f.valid = 0;
        for r in 0..k.min(K_MAX) {
            let Some(ur) = h.get(order[r]) else {
                break;
            };
            let inv_r = inv[r];
            // u_r^H h_c for c < r, and u_r^H a last (one pass over u_r per four; slot r holds
            // a for this row only).
            hs[r] = a;
            dotc_many(ur, &hs[..=r], &mut g);
            hs[r] = ur;
            // Row r of L: G_rc = sum_l L_rl conj(L_cl), G_rr = |u_r|^2 = 1 (0 without a channel).
            let mut d = if inv_r > T::zero() {
                T::one()
            } else {
                T::zero()
            };
            for c in 0..r {
                let mut s = g[c].scale(inv_r * inv[c]);
                for t in 0..c {
                    s = sub_mul(s, l[r][t], l[c][t].conj());
                }
                let lrc = s.unscale(l[c][c].re);
                d -= lrc.norm_sqr();
                l[r][c] = lrc;
            }
            if !(d > T::lit(PIVOT_MIN * PIVOT_MIN)) {
                break;
            }
            let lrr = d.root();
            l[r][r] = Complex::new(lrr, T::zero());
            // Row r of M = L^{-1}, and the forward substitutions for x and y.
            let (mut sx, mut sy) = (z[r], g[r].scale(inv_r));
            for c in 0..r {
                sx = sub_mul(sx, l[r][c], f.x[c]);
                sy = sub_mul(sy, l[r][c], f.y[c]);
            }
            f.x[r] = sx.unscale(lrr);
            f.y[r] = sy.unscale(lrr);
            f.m[r][r] = Complex::new(T::one() / lrr, T::zero());
            for c in 0..r {
                let mut s = zero;
                for t in c..r {
                    s = add_mul(s, l[r][t], f.m[t][c]);
                }
                f.m[r][c] = -s.unscale(lrr);
            }
            f.valid = r + 1;
        }
    }
}

/// Schedule-independent quantities, normalised for `f32`, users in correlation order: the
/// unit directions u_i = h_{order_i} inv_i (the problem's channels scaled, not stored), gains
/// g_i = |h_i|^2 / sigma_i^2, the unit wiretap direction e, the
/// normalised uncertainty sigma_h / |h^_be| and leakage limit, and the Gram-domain [`Factor`].
pub(super) struct Prepared<T: Real> {
    pub(super) mse: MseModel<T>,
    pub(super) order: [usize; K_MAX],
    /// inv_i = 1 / |h_{order_i}| (0 for a zero channel).
    pub(super) inv: [T; K_MAX],
    pub(super) gain: [T; K_MAX],
    pub(super) e: Steering<T>,
    pub(super) factor: Factor<T>,
    pub(super) sigma: T,
    /// (|e| + sigma)^2 = (1 + sigma)^2: the rounding scale of the leakage bounds.
    pub(super) reach2: T,
    pub(super) leak_limit: T,
    pub(super) gamma_core: T,
    pub(super) sinr_design: T,
    pub(super) sinr_check: T,
    pub(super) power: T,
}

/// Validates the problem and prepares it.
#[inline(never)]
pub(super) fn prepare<T: Real>(p: &SlotProblem<T>, pre: &mut Prepared<T>) -> Result<(), Error> {
    pre.mse = p.checked_mse_model()?;
    let params = &p.params;
    let c = p.correlations();
    pre.order = c.order;
    let (users, hn) = (params.users.min(K_MAX), c.hn);
    // u_i^H e = h^H h^_be / (|h| |h^_be|), from the correlations' inner products.
    let zero = Complex::new(T::zero(), T::zero());
    let mut z = [zero; K_MAX];
    for i in 0..K_MAX {
        let o = pre.order[i];
        let (u, g) = (&mut pre.inv[i], &mut pre.gain[i]);
        *u = T::zero();
        *g = T::zero();
        if let (Some(n2), Some(zb)) = (c.n2.get(o), c.zb.get(o)) {
            if *n2 > T::zero() {
                *u = T::one() / n2.root();
                *g = *n2 / params.noise_user;
                z[i] = zb.scale(*u / hn);
            }
        }
    }
    pre.e = scaled(&p.h_be, T::one() / hn);
    pre.factor
        .build((&p.h, &pre.order, &pre.inv), users, &pre.e, &z, &p.a_e);
    let sigma = p.sigma_h2.root() / hn;
    let gamma = leakage_target(params);
    let gamma_core = gamma * (T::one() - T::lit(LEAKAGE_MARGIN));
    let me = T::lit(M_E as f64);
    let big_gamma = sinr_target(params);
    pre.sigma = sigma;
    pre.reach2 = (T::one() + sigma) * (T::one() + sigma);
    pre.leak_limit = gamma_core * params.noise_eve / (me * hn * hn);
    pre.gamma_core = gamma_core;
    pre.sinr_design = big_gamma * (T::one() + T::lit(SINR_DESIGN_MARGIN));
    pre.sinr_check = big_gamma * (T::one() + T::lit(SINR_CHECK_MARGIN));
    pre.power = params.p_max * (T::one() - T::lit(POWER_MARGIN));
    Ok(())
}

impl<T: Real> Prepared<T> {
    /// K_p: the largest schedule (at most `users`) whose zero-forcing powers and AN null space
    /// pass [`Schedule::reset`]'s tests, incrementally: adding user r raises |c_i|^2 by |M_ri|^2
    /// for every i <= r and lowers |v|^2 by |y_r|^2, so all schedules cost O(K^2).
    pub(super) fn power_feasible(&self, users: usize) -> usize {
        let f = &self.factor;
        let (mut p_users, mut v2) = (T::zero(), f.a2);
        let mut k_p = 0;
        for r in 0..users.min(f.valid) {
            for i in 0..=r {
                p_users += self.sinr_design * f.m[r][i].norm_sqr() / self.gain[i];
            }
            v2 -= f.y[r].norm_sqr();
            if !(v2 > T::lit(NULL_SPACE_MIN) * f.a2 && self.power - p_users > T::zero()) {
                break;
            }
            k_p = r + 1;
        }
        k_p
    }

    /// All zero, to be filled in place by [`prepare`] (the firmware's stack is small).
    pub(super) fn zeroed() -> Self {
        let zero = Complex::new(T::zero(), T::zero());
        Self {
            mse: MseModel {
                tr0: T::zero(),
                rank: 0,
                b: [[T::zero(); 6]; 6],
                s: [[T::zero(); 6]; 6],
            },
            order: [0; K_MAX],
            inv: [T::zero(); K_MAX],
            gain: [T::zero(); K_MAX],
            e: Steering::zeros(),
            factor: Factor {
                m: [[zero; K_MAX]; K_MAX],
                x: [zero; K_MAX],
                y: [zero; K_MAX],
                a2: T::zero(),
                ae: zero,
                valid: 0,
            },
            sigma: T::zero(),
            reach2: T::zero(),
            leak_limit: T::zero(),
            gamma_core: T::zero(),
            sinr_design: T::zero(),
            sinr_check: T::zero(),
            power: T::zero(),
        }
    }
}

/// One schedule's zero-forcing design in the Gram domain: user i gets the beam
/// w_i = sqrt(p_i) c_i / |c_i| + m_i v^ (m_i its robust mask, v^ the unit AN direction), the AN
/// beam is sqrt(p_e) v^. Since v^ is orthogonal to every served channel, user i's SINR is
/// g_i p_i / |c_i|^2 whatever the masks, so p_i = Gamma' |c_i|^2 / g_i meets C2 exactly, and the
/// AN takes the rest of the budget: p_e = p_max - sum_i (p_i + |m_i|^2).
pub(super) struct Schedule<T: Real> {
    pub(super) k: usize,
    /// User powers p_i (W) and their square roots.
    pub(super) p: [T; K_MAX],
    pub(super) sqrt_p: [T; K_MAX],
    /// |c_i|^2 = (G^{-1})_ii.
    pub(super) c2: [T; K_MAX],
    /// Mask coefficients m_i.
    pub(super) mask: [Complex<T>; K_MAX],
    /// (c_i / |c_i|)^H e.
    pub(super) eta1: [Complex<T>; K_MAX],
    /// v^^H e.
    pub(super) eta2: Complex<T>,
    /// |v|^2 (the sensing gain is p_e |v|^2).
    pub(super) v2: T,
}

impl<T: Real> Schedule<T> {
    /// [`Schedule::reset`] into a new schedule (`None` where it fails).
    #[cfg(test)]
    pub(super) fn new(pre: &Prepared<T>, k: usize) -> Option<Self> {
        let mut s = Self::zeroed();
        s.reset(pre, k).then_some(s)
    }

    /// All zero, K~ = 0 (a buffer for [`Schedule::reset`]).
    pub(super) fn zeroed() -> Self {
        let zero = Complex::new(T::zero(), T::zero());
        Self {
            k: 0,
            p: [T::zero(); K_MAX],
            sqrt_p: [T::zero(); K_MAX],
            c2: [T::zero(); K_MAX],
            mask: [zero; K_MAX],
            eta1: [zero; K_MAX],
            eta2: zero,
            v2: T::zero(),
        }
    }

    /// The zero-forcing schedule of the first `k` users, written in place (no copy through the
    /// stack), or `false` if its Gram matrix is ill-conditioned, the AN has no null space left
    /// or the SINRs alone exceed the budget (the buffer is then partly written).
    pub(super) fn reset(&mut self, pre: &Prepared<T>, k: usize) -> bool {
        let f = &pre.factor;
        if k > f.valid {
            return false;
        }
        let zero = Complex::new(T::zero(), T::zero());
        let s = self;
        s.k = k;
        s.mask = [zero; K_MAX];
        s.v2 = f.a2;
        let mut yx = zero;
        for l in 0..k {
            s.v2 -= f.y[l].norm_sqr();
            yx = add_conj_mul(yx, f.y[l], f.x[l]);
        }
        if !(s.v2 > T::lit(NULL_SPACE_MIN) * f.a2) {
            return false;
        }
        s.eta2 = (f.ae - yx).unscale(s.v2.root());
        for i in 0..k {
            let (mut c2, mut ce) = (T::zero(), zero);
            for l in i..k {
                c2 += f.m[l][i].norm_sqr();
                ce = add_conj_mul(ce, f.m[l][i], f.x[l]);
            }
            s.c2[i] = c2;
            s.eta1[i] = ce.unscale(c2.root());
            s.p[i] = pre.sinr_design * c2 / pre.gain[i];
            s.sqrt_p[i] = s.p[i].root();
        }
        s.an_power(pre) > T::zero()
    }

    /// p_e = p_max - sum_i (p_i + |m_i|^2).
    pub(super) fn an_power(&self, pre: &Prepared<T>) -> T {
        let mut p = pre.power;
        for i in 0..self.k {
            p -= self.p[i] + self.mask[i].norm_sqr();
        }
        p
    }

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
    /// A user that passed in an earlier round with the same mask is not certified again while
    /// its bound at that AN power p' plus gamma (p' - p_e) (1 + sigma)^2 stays within the limit:
    /// in the basis of [`Schedule::leakage`] the AN enters as -gamma p_e |z_2|^2 with
    /// |z_2| <= |eta2| + sigma <= 1 + sigma over the ball, and the rounding allowance falls with
    /// p_e, so that sum bounds its leakage at p_e (an upper bound, like the certificate).
    pub(super) fn make_robust(&mut self, pre: &Prepared<T>) -> Option<T> {
        let zero = Complex::new(T::zero(), T::zero());
        if !self.may_pass(pre) {
            return None;
        }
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
            }
            if all_pass {
                return Some(p_e);
            }
        }
        None
    }

    /// A necessary condition for [`Schedule::make_robust`] to succeed, O(1) per user. In the basis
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
    pub(super) fn may_pass(&self, pre: &Prepared<T>) -> bool {
        let p_e0 = self.an_power(pre);
        let slack = T::one() + T::lit(SCREEN_SLACK);
        (0..self.k).all(|i| {
            let (floor, an) = self.leakage_floor(pre, i, p_e0);
            !(floor > (pre.leak_limit + an) * slack)
        })
    }

    /// The lower bound of [`Schedule::may_pass`] on user i's [`Schedule::leakage`] for every mask
    /// and every AN power up to `p_e0`, as (floor, an): the bound is floor - an.
    pub(super) fn leakage_floor(&self, pre: &Prepared<T>, i: usize, p_e0: T) -> (T, T) {
        let g = pre.gamma_core * p_e0;
        let (e2, p) = (self.eta2.norm_sqr(), self.p[i]);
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
        let golden = |lo: T, hi: T| golden_section(|x| self.leakage(pre, i, p_e, coef(x)), lo, hi);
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

    /// The beams as vectors into `out`: c_i = U G^{-1} e_i with G^{-1} = M^H M over the prefix,
    /// v = a - U G^{-1} U^H a (G^{-1} U^H a = M^H y). `false` if v vanished.
    pub(super) fn beams(
        &self,
        pre: &Prepared<T>,
        h: &[Steering<T>; K_MAX],
        a: &Steering<T>,
        p_e: T,
        out: &mut Precoders<T>,
    ) -> bool {
        let f = &pre.factor;
        let k = self.k.min(K_MAX);
        let zero = Complex::new(T::zero(), T::zero());
        // The served channels in schedule order, and a buffer for one beam's coefficients.
        let mut hs = [a; K_MAX + 1];
        for j in 0..k {
            let Some(hj) = h.get(pre.order[j]) else {
                return false;
            };
            hs[j + 1] = hj;
        }
        let mut cs = [zero; K_MAX + 1];
        for j in 0..k {
            let mut t = zero;
            for l in j..k {
                t = add_conj_mul(t, f.m[l][j], f.y[l]);
            }
            cs[j] = -t.scale(pre.inv[j]);
        }
        let mut v = *a;
        axpy_many(&mut v, &hs[1..=k], &cs[..k]);
        let vn = dotc(&v, &v).re.root();
        if !(vn > zero.re) {
            return false;
        }
        let v_hat = scaled(&v, T::one() / vn);
        jam_only_into(out, &v_hat, p_e);
        hs[0] = &v_hat;
        for i in 0..k {
            let user = pre.order[i];
            let (Some(s), Some(w)) = (out.served.get_mut(user), out.w.get_mut(user)) else {
                return false;
            };
            // (w is zero: jam_only_into cleared every beam.)
            *s = true;
            // w = m_i v^ + sum_j (G^{-1})_ji sqrt(p_i / |c_i|^2) u_j, the terms in this order.
            cs[0] = self.mask[i];
            let scale = (self.p[i] / self.c2[i]).root();
            for j in 0..k {
                // (G^{-1})_ji = sum_{l >= max(i, j)} conj(M_lj) M_li.
                let mut g = zero;
                for l in i.max(j)..k {
                    g = add_conj_mul(g, f.m[l][j], f.m[l][i]);
                }
                cs[j + 1] = g.scale(scale * pre.inv[j]);
            }
            axpy_many(w, &hs[..=k], &cs[..=k]);
        }
        true
    }
}

/// [`Precoders::jam_only`] written into `out` in place (no 1.4 KiB temporary on the firmware's
/// stack).
pub fn jam_only_into<T: Real>(out: &mut Precoders<T>, beam: &Steering<T>, p: T) {
    out.served = [false; K_MAX];
    for w in out.w.iter_mut() {
        *w = Steering::zeros();
    }
    out.w_e = Precoders::jam_beam(beam, p);
}

/// Golden-section minimisation of `f` over [lo, hi] (GOLDEN_STEPS + 2 evaluations): the best
/// point found and its value.
pub(super) fn golden_section<T: Real>(f: impl Fn(T) -> T, lo: T, hi: T) -> (T, T) {
    let r = T::lit(0.618_033_988_749_894_8);
    let (mut a, mut b) = (lo, hi);
    let mut x1 = b - r * (b - a);
    let mut x2 = a + r * (b - a);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..GOLDEN_STEPS {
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
    let floor = if floor > T::zero() { floor } else { T::zero() };
    reach * reach - g * floor * floor
}

/// The acceptance test on the vectors (what the exact verifier checks, with margins): every
/// served user's SINR, interference included, at least Gamma (1 + SINR_CHECK_MARGIN), and its
/// robust leakage certificate ([`worst_case_leakage`]) within the limit.
pub(super) fn accept<T: Real>(
    pre: &Prepared<T>,
    h: &[Steering<T>; K_MAX],
    k: usize,
    precoders: &Precoders<T>,
) -> bool {
    let w_e = &precoders.w_e;
    let k = k.min(K_MAX);
    // Shared by every user's leakage certificate (leakage_from_products).
    let [vv, ve] = dotc_n(w_e, [w_e, &pre.e]);
    let an = (vv.re, ve, dotc(&pre.e, &pre.e).re.root());
    // |w_e^H e| / |w_e| (0 without AN: the triangle bound then has no AN term).
    let an_e = if an.0 > T::zero() {
        ve.norm_sqr().root() / an.0.root()
    } else {
        T::zero()
    };
    // The served beams in schedule order, then the AN beam.
    let mut ws = [w_e; K_MAX + 1];
    for j in 0..k {
        let Some(w) = precoders.w.get(pre.order[j]) else {
            return false;
        };
        ws[j] = w;
    }
    ws[k] = w_e;
    let zero = Complex::new(T::zero(), T::zero());
    let mut uw = [zero; K_MAX + 1];
    for i in 0..k {
        // With u = h inv: g |u^H x|^2 = g inv^2 |h^H x|^2.
        let g = pre.gain[i] * pre.inv[i] * pre.inv[i];
        let Some(u) = h.get(pre.order[i]) else {
            return false;
        };
        // u^H w_j for every served beam and the AN beam, in one pass per four.
        dotc_many(u, &ws[..=k], &mut uw);
        let mut interference = uw[k].norm_sqr();
        for j in (0..k).filter(|j| *j != i) {
            interference += uw[j].norm_sqr();
        }
        let sinr = g * uw[i].norm_sqr() / (T::one() + g * interference);
        if !(sinr >= pre.sinr_check) {
            return false;
        }
        let w = ws[i];
        let [w2, wh] = dotc_n(w, [w, &pre.e]);
        // The triangle bound first (with the allowance of the certificate's scale).
        let reach = an.2 + pre.sigma;
        let allowance = T::lit(LEAKAGE_ROUNDING) * (w2.re + pre.gamma_core * an.0) * reach * reach;
        let quick = quick_leakage(
            (wh.norm_sqr().root(), w2.re),
            (an_e, pre.gamma_core * an.0),
            pre.sigma,
        );
        if quick + allowance <= pre.leak_limit {
            continue;
        }
        let products = BeamProducts {
            w2: w2.re,
            wv: dotc(w, w_e),
            wh,
        };
        let b = leakage_from_products(&products, an, pre.sigma, pre.gamma_core)
            .unwrap_or_else(|| worst_case_leakage(&pre.e, pre.sigma, w, w_e, pre.gamma_core));
        if !(b.value + T::lit(LEAKAGE_ROUNDING) * b.scale <= pre.leak_limit) {
            return false;
        }
    }
    true
}

/// The robust zero-forcing schedule of the first `k >= 1` users in the Gram domain, or `None`:
/// zero forcing with the AN in the users' null space ([`Schedule::reset`]) and robust masking
/// ([`Schedule::make_robust`]), written into `s` (the caller's buffer); returns its AN power.
#[inline(never)]
pub(super) fn robust_schedule<T: Real>(
    pre: &Prepared<T>,
    k: usize,
    s: &mut Schedule<T>,
) -> Option<T> {
    if !s.reset(pre, k) {
        return None;
    }
    s.make_robust(pre)
}
