//! Robust zero forcing in the Gram domain: one Cholesky factorisation of the users' Gram matrix
//! serves every schedule (the masking of a schedule: `masking`).

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The triangular factorisations read most clearly with row and column indices.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::array::{
    add_conj_mul, add_mul, dotc_many, dotc_many2, dotc_n, entries, entries_mut, sub_mul,
};
use crate::params::M_TX;

/// Smallest Cholesky pivot L_ii of the users' Gram matrix a schedule may have: below it the
/// zero-forcing beams are numerically meaningless (their power grows as 1 / L_ii^2).
pub(super) const PIVOT_MIN: f64 = 1e-3;
/// Smallest fraction |(I - P_U) a|^2 / |a|^2 of the steering vector left for the AN.
pub(super) const NULL_SPACE_MIN: f64 = 1e-6;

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

/// [`axpy_n`] over any number of terms (six per pass over y, the last 1-5 in one more pass, in
/// order):
/// y += sum_j `xs[j]` `cs[j]` over the shorter of the two.
pub(super) fn axpy_many<T: Real>(y: &mut Steering<T>, xs: &[&Steering<T>], cs: &[Complex<T>]) {
    let n = xs.len().min(cs.len());
    let (xs, cs) = (xs.get(..n).unwrap_or(&[]), cs.get(..n).unwrap_or(&[]));
    let (mut xs6, mut cs6) = (xs.chunks_exact(6), cs.chunks_exact(6));
    for (x, c) in (&mut xs6).zip(&mut cs6) {
        if let ([x0, x1, x2, x3, x4, x5], [c0, c1, c2, c3, c4, c5]) = (x, c) {
            axpy_n(y, [x0, x1, x2, x3, x4, x5], [*c0, *c1, *c2, *c3, *c4, *c5]);
        }
    }
    // The last 1-5 terms in one pass too.
    match (xs6.remainder(), cs6.remainder()) {
        ([x0], [c0]) => axpy_n(y, [x0], [*c0]),
        ([x0, x1], [c0, c1]) => axpy_n(y, [x0, x1], [*c0, *c1]),
        ([x0, x1, x2], [c0, c1, c2]) => axpy_n(y, [x0, x1, x2], [*c0, *c1, *c2]),
        ([x0, x1, x2, x3], [c0, c1, c2, c3]) => axpy_n(y, [x0, x1, x2, x3], [*c0, *c1, *c2, *c3]),
        ([x0, x1, x2, x3, x4], [c0, c1, c2, c3, c4]) => {
            axpy_n(y, [x0, x1, x2, x3, x4], [*c0, *c1, *c2, *c3, *c4])
        }
        _ => {}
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
    /// The user whose beam is relieved from zero forcing (`relief`; none after
    /// [`Schedule::reset`]).
    pub(super) relief: Relief<T>,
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
            relief: Relief::none(),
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
        s.relief = Relief::none();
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

    /// The beams as vectors into `out`, through the orthonormal basis Q = U M^H of the served
    /// channels (G = L L^H, M = L^{-1}, so Q^H Q = I): q_l = sum_{j <= l} conj(M_lj) u_j, then
    /// c_i = U G^{-1} e_i = Q M e_i = sum_{l >= i} M_li q_l and v = a - U G^{-1} U^H a = a - Q y.
    /// k (k + 1) / 2 vector terms for Q and as many for the beams, no entries of G^{-1} (the
    /// k^3 / 3 complex products that forming them took). `false` if v vanished.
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
        // The beam slot of each served user: q_l lives there until w_l replaces it.
        let mut slot = [0usize; K_MAX];
        for (s, o) in slot.iter_mut().zip(pre.order.iter()).take(k) {
            if *o >= K_MAX {
                return false;
            }
            *s = *o;
        }
        out.served = [false; K_MAX];
        for w in out.w.iter_mut() {
            *w = Steering::zeros();
        }
        let mut hs = [a; K_MAX];
        for j in 0..k {
            hs[j] = &h[slot[j]];
        }
        let mut cs = [zero; K_MAX + 2];
        for l in 0..k {
            for j in 0..=l {
                cs[j] = f.m[l][j].conj().scale(pre.inv[j]);
            }
            axpy_many(&mut out.w[slot[l]], &hs[..=l], &cs[..=l]);
        }
        let mut v = *a;
        {
            let mut qs = [a; K_MAX];
            for l in 0..k {
                qs[l] = &out.w[slot[l]];
                cs[l] = -f.y[l];
            }
            axpy_many(&mut v, &qs[..k], &cs[..k]);
        }
        let vn = dotc(&v, &v).re.root();
        if !(vn > zero.re) {
            return false;
        }
        let v_hat = scaled(&v, T::one() / vn);
        out.w_e = Precoders::jam_beam(&v_hat, p_e);
        // The relieved user's beam w_h = m_h v^ + sqrt(p_h) / |x| ((1 - alpha) c_h + alpha u_h),
        // c_h = sum_{l >= h} M_lh q_l, is built while q_h is in its slot; it takes the slot
        // after the zero-forcing beams.
        let relief = &self.relief;
        let mut relieved = Steering::zeros();
        if let Some(i) = relief.user.filter(|&i| i < k) {
            let scale = self.sqrt_p[i] / relief.norm;
            let (a, b) = (relief.alpha * scale, (T::one() - relief.alpha) * scale);
            let mut qs = [&v_hat; K_MAX + 2];
            cs[0] = self.mask[i];
            qs[1] = hs[i];
            cs[1] = Complex::new(a * pre.inv[i], T::zero());
            for l in i..k {
                qs[l - i + 2] = &out.w[slot[l]];
                cs[l - i + 2] = f.m[l][i].scale(b);
            }
            axpy_many(&mut relieved, &qs[..k - i + 2], &cs[..k - i + 2]);
        }
        for i in 0..k {
            if relief.user == Some(i) {
                continue;
            }
            // w_i = m_i v^ + sqrt(p_i / |c_i|^2) sum_{l >= i} M_li q_l, the terms in this order;
            // q_i is not needed after w_i, so w_i takes its slot.
            let scale = (self.p[i] / self.c2[i]).root();
            let mut w = Steering::zeros();
            {
                let mut qs = [&v_hat; K_MAX + 1];
                cs[0] = self.mask[i];
                for l in i..k {
                    qs[l - i + 1] = &out.w[slot[l]];
                    cs[l - i + 1] = f.m[l][i].scale(scale);
                }
                axpy_many(&mut w, &qs[..=k - i], &cs[..=k - i]);
            }
            out.w[slot[i]] = w;
            out.served[slot[i]] = true;
        }
        if let Some(i) = relief.user.filter(|&i| i < k) {
            out.w[slot[i]] = relieved;
            out.served[slot[i]] = true;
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

/// The acceptance test on the vectors (what the exact verifier checks, with margins): every
/// served user's SINR, interference included, at least Gamma (1 + SINR_CHECK_MARGIN), and, with
/// `C3_OVER_BALL` (the paper's ball), its robust leakage certificate over the ball
/// ([`worst_case_leakage`]) within the limit; without it the caller certifies C3 over its own
/// set ([`allocate_over_set`](super::allocate_over_set)). A constant, so the ball's test has no
/// branch for it.
pub(super) fn accept<T: Real, const C3_OVER_BALL: bool>(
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
    // User i's test from uw = u_i^H w_j for every served beam and the AN beam (last).
    let passes = |i: usize, uw: &[Complex<T>]| -> bool {
        // With u = h inv: g |u^H x|^2 = g inv^2 |h^H x|^2.
        let g = pre.gain[i] * pre.inv[i] * pre.inv[i];
        let mut interference = uw[k].norm_sqr();
        for j in (0..k).filter(|j| *j != i) {
            interference += uw[j].norm_sqr();
        }
        let sinr = g * uw[i].norm_sqr() / (T::one() + g * interference);
        if !(sinr >= pre.sinr_check) {
            return false;
        }
        if !C3_OVER_BALL {
            return true;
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
            return true;
        }
        let products = BeamProducts {
            w2: w2.re,
            wv: dotc(w, w_e),
            wh,
        };
        let b = leakage_from_products(&products, an, pre.sigma, pre.gamma_core)
            .unwrap_or_else(|| worst_case_leakage(&pre.e, pre.sigma, w, w_e, pre.gamma_core));
        b.value + T::lit(LEAKAGE_ROUNDING) * b.scale <= pre.leak_limit
    };
    // Two users per pass over the beams (each beam entry loaded once for both), the last one of
    // an odd count alone.
    let mut uw = [[zero; K_MAX + 1]; 2];
    for i in (0..k).step_by(2) {
        let Some(u0) = h.get(pre.order[i]) else {
            return false;
        };
        if i + 1 < k {
            let Some(u1) = h.get(pre.order[i + 1]) else {
                return false;
            };
            dotc_many2([u0, u1], &ws[..=k], &mut uw);
            if !passes(i, &uw[0][..=k]) || !passes(i + 1, &uw[1][..=k]) {
                return false;
            }
        } else {
            dotc_many(u0, &ws[..=k], &mut uw[0]);
            if !passes(i, &uw[0][..=k]) {
                return false;
            }
        }
    }
    true
}

/// The robust schedule of the first `k >= 1` users in the Gram domain, or `None`: zero forcing
/// with the AN in the users' null space ([`Schedule::reset`]) and robust masking
/// ([`Schedule::make_robust`]); where the screen rejects zero forcing, the user it rejects
/// relieved first ([`Schedule::relieve`]; `h` the problem's channels). Written into `s` (the caller's buffer);
/// returns its AN power.
#[inline(never)]
pub(super) fn robust_schedule<T: Real>(
    pre: &Prepared<T>,
    h: &[Steering<T>; K_MAX],
    k: usize,
    s: &mut Schedule<T>,
) -> Option<T> {
    if !s.reset(pre, k) {
        return None;
    }
    match s.screen(pre) {
        Screen::Passes => {}
        Screen::Rejects(i) if s.relieve(pre, i, h) => {}
        _ => return None,
    }
    s.make_robust(pre)
}
