//! The robust leakage certificate over a covariance-shaped uncertainty set (docs/design.md §4,
//! "ISNC-E: an uncertainty set shaped by the covariance"): fixed size, no heap, `f32` or `f64`.
//!
//! The set is S = { M z + r : z in R^3, |z| <= 1, r in C^16, |r| <= rho } with M = kappa J L:
//! the position error's ellipsoid { e : e^T C^{-1} e <= kappa^2 } (C = L L^T) through the
//! channel's Jacobian J (`crate::channel::los_jacobian`), plus a ball for the linearisation's
//! residual. The bound on max over d in S of (h + d)^H A (h + d), A = w w^H - gamma v v^H, is the
//! two-multiplier S-procedure: for mu > max(lambda_1, 0), maximising over r first,
//! max_r <= mu rho^2 + c^H B(mu) c with B(mu) = mu A (mu I - A)^{-1} and c = h + M z, a real
//! quadratic in z whose maximum over |z| <= 1 is a 3-dimensional trust-region problem, exact by
//! its dual min over tau of tau + g^T (tau I - H)^{-1} g. The bound psi(mu) is convex in mu; its
//! slope (Danskin) is rho^2 less the residual maximiser's squared norm, whose root the Illinois
//! method finds; every mu is a bound. Without the residual it is exact (B = A). Used by ISNC-E's
//! allocation, [`allocate_over_set`], on the host and on the board (docs/design.md §4).
//!
//! A has rank 2, so everything lives in the basis of [`super::worst_case_leakage`]
//! (q1 = w / |w|, q2 ∝ v - q1 (q1^H v)) and then A's eigenbasis there: h and the three columns of
//! M enter by 8 inner products of length 16, the rest is 2-, 3- and 3 x 3 arithmetic.

use super::search::{jam_only, largest_guided, materialize};
use super::*;
use crate::params::M_TX;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// The set's level kappa^2 on the NEES of the predicted position: the 0.9995 quantile of the true
/// NEES over the ISNC runs of calibration seeds 1-20 of the `paper` preset and four other GU
/// layouts (18 700 slots; `examples/ellipsoid_size`, docs/design.md §4), where the chi-square(3)
/// quantile of a consistent covariance would be 17.7 (the turns make the tail heavy).
pub const SET_LEVEL: f64 = 99.6;
/// The residual ball's size in units of [`residual_unit`]: rho^2 = SET_RESIDUAL x unit, the 0.9995
/// quantile of the true linearisation residual |h(q_e) - h(q^) - J (q_e - q^)|^2 in these units
/// over the same calibration slots whose NEES is at most [`SET_LEVEL`]. With it, the union bound
/// gives the set a coverage of at least 0.999 on the calibration slots.
pub const SET_RESIDUAL: f64 = 125.9;
/// The scales of sigma_h^2 of the core's designs tried against the set ([`allocate_over_set`]),
/// powers of four so that the scaled radii are exact. Measured with five scales (also 1/64 and
/// 1/16) on `paper` (two flights, 374 slots): the first design passed the set in 680 of the
/// 745 schedules that passed, 1/64 and 1/16 in 5, and 594 schedules failed all five; these
/// three design a third fewer (2 138 against 3 319 designs) at the same served users (`isnc
/// reproduce`: 2.536 against 2.531 bit/s/Hz on `paper`, 1.218 / 1.284 against 1.225 / 1.284
/// on GU layouts 11 / 23).
pub const SET_FAMILY: [f64; 3] = [0.0, 0.25, 1.0];

/// Illinois steps (at most) over the residual ball's multiplier.
const SET_MULTIPLIER_STEPS: usize = 40;
/// Newton steps (at most) of the 3-dimensional trust-region dual.
const TRUST_REGION_STEPS: usize = 20;

/// The uncertainty set S = { M z + r : |z| <= 1 (z real), |r| <= rho } around the predicted
/// wiretap channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidSet<T: Real> {
    /// M = kappa J L: the image of the unit ball of the whitened position error (16 x 3).
    pub m: SMatrix<Complex<T>, M_TX, 3>,
    /// rho: the radius of the residual ball.
    pub rho: T,
}

impl<T: Real> EllipsoidSet<T> {
    /// The same set in another scalar type, each real rounded once.
    pub fn cast<U: Real>(&self) -> EllipsoidSet<U> {
        EllipsoidSet {
            m: self
                .m
                .map(|z| Complex::new(crate::cast(z.re), crate::cast(z.im))),
            rho: crate::cast(self.rho),
        }
    }

    /// The set scaled by `k`: { k d : d in the set } (M k, rho k).
    pub fn scaled(&self, k: T) -> Self {
        Self {
            m: self.m * Complex::new(k, T::zero()),
            rho: self.rho * k,
        }
    }

    /// The on-board set of a slot: J = dh/dq at the predicted E-UAV position `q_e` from the
    /// planned `q_b` ([`crate::channel::los_jacobian`]), C = `c_pos` (the position block of the
    /// prediction covariance) = L L^T, M = sqrt(`kappa2`) J L and rho^2 = `residual` x
    /// [`residual_unit`]. Errors: those of the Jacobian; [`Error::NotPositiveDefinite`] for C.
    pub fn around(
        beta0: T,
        q_b: &Vector3<T>,
        q_e: &Vector3<T>,
        c_pos: &Matrix3<T>,
        (kappa2, residual): (T, T),
    ) -> Result<Self, Error> {
        let (h, jac) = crate::channel::los_with_jacobian(beta0, q_b, q_e)?;
        let l = crate::linalg::cholesky(c_pos)
            .ok_or(Error::NotPositiveDefinite {
                what: "the predicted position covariance",
            })?
            .l();
        let jl = jac * l.map(|x| Complex::new(x, T::zero()));
        Ok(Self {
            m: jl * Complex::new(kappa2.root(), T::zero()),
            rho: (residual * residual_unit(&jl, &h)).root(),
        })
    }
}

/// The scale of the linearisation's residual for the position error's factor J L and the
/// channel h: sum_m |(J L)_m|^4 / |h_m|^2 over the elements m. A position error e = L z moves
/// element m's phase by about (J L)_m z / h_m, and the second-order term of e^{-j phi} is
/// |h_m| |delta phi|^2 / 2, so |r|^2 ~ sum_m |(J L)_m z|^4 / (4 |h_m|^2): this unit times a
/// constant of the order of |z|^4.
pub fn residual_unit<T: Real>(jl: &SMatrix<Complex<T>, M_TX, 3>, h: &Steering<T>) -> T {
    let mut unit = T::zero();
    for m in 0..M_TX {
        let row = jl.row(m).norm_squared();
        unit += row * row / h[m].norm_sqr();
    }
    unit
}

/// max over |z| <= 1 (z in R^3) of z^T H z + 2 g^T z: the trust-region dual
/// phi(tau) = tau + sum_i p_i / (tau - lambda_i), p_i = (v_i^T g)^2, minimised over
/// tau > max(lambda_max(H), 0) (every tau is an upper bound; the minimum is the exact maximum).
/// Its stationary point, |z(tau)| = 1 with S(tau) = |z(tau)|^2 = sum_i p_i / (tau - lambda_i)^2,
/// by safeguarded Newton steps on the Moré-Sorensen form q = 1 / sqrt(S) - 1 (increasing and
/// concave in tau, so Newton from the left climbs monotonically), from the largest one-term root.
fn trust_region_3<T: Real>(h: &Matrix3<T>, g: &Vector3<T>) -> (T, Vector3<T>) {
    let zero = T::zero();
    let (lambda, vectors) = crate::linalg::symmetric_eigen_3(h);
    let gp = vectors.transpose() * g;
    let p = gp.component_mul(&gp);
    // The largest eigenvalue by comparisons (nalgebra's `max` is LLVM's maxnum, whose sign of
    // a zero result is unspecified).
    let tau_lo = lambda[0]
        .at_least(lambda[1])
        .at_least(lambda[2])
        .at_least(zero);
    let gn = p.sum().root();
    // The maximiser z(tau) = (tau I - H)^{-1} g (on the sphere at the root; for the hard case
    // and g = 0 its part along the top eigenvector is left out, and the value stays a bound).
    let point = |t: T| {
        let c = Vector3::from_fn(|i, _| gp[i] / (t + tau_lo - lambda[i]));
        vectors * c
    };
    if !(gn > zero) {
        return (tau_lo + gn, Vector3::zeros());
    }
    // In t = tau - tau_lo: every tau - lambda_i >= t, so S <= 1 from t = |g| on.
    let den = |t: T, i: usize| t + tau_lo - lambda[i];
    let phi = |t: T| tau_lo + t + (0..3).fold(zero, |a, i| a + p[i] / den(t, i));
    let (lo, hi) = (gn * T::lit(1e-7), gn * T::lit(1.000_001));
    let s_at = |t: T| (0..3).fold(zero, |a, i| a + p[i] / (den(t, i) * den(t, i)));
    if s_at(lo) <= T::one() {
        return (phi(lo), point(lo));
    }
    let mut t = lo;
    for i in 0..3 {
        let ti = p[i].root() - (tau_lo - lambda[i]);
        if ti > t && ti < hi {
            t = ti;
        }
    }
    let terms = |t: T| {
        let (mut s_sum, mut s_der) = (zero, zero);
        for i in 0..3 {
            let d = den(t, i);
            let c = p[i] / (d * d);
            s_sum += c;
            s_der += c / d;
        }
        (s_sum, s_der)
    };
    let (t, hi) = secular_newton(
        terms,
        T::one(),
        t,
        (t, hi),
        (TRUST_REGION_STEPS, T::lit(1e-6), T::lit(1e-9)),
    );
    let (at_t, at_hi) = (phi(t), phi(hi));
    if at_hi < at_t {
        (at_hi, point(hi))
    } else {
        (at_t, point(t))
    }
}

/// The set's coordinates in A's eigenbasis within span{w, v}: per eigenvalue lambda_i, the
/// centre's coordinate zeta_i and the columns' n_i (3 complex), read as
/// R_i = Re(conj(n_i) n_i^T), s_i = Re(conj(n_i) zeta_i), p_i = |zeta_i|^2.
struct Coordinates<T: Real> {
    lambda: [T; 2],
    zeta: [Complex<T>; 2],
    n: [[Complex<T>; 3]; 2],
    r: [Matrix3<T>; 2],
    s: [Vector3<T>; 2],
    p: [T; 2],
}

impl<T: Real> Coordinates<T> {
    /// h^H B h + max_{|z| <= 1} [2 Re(h^H B M) z + z^T Re(M^H B M) z] for B with the
    /// eigenvalues `b` in A's eigenbasis, and the maximiser's coordinates |zeta_i + n_i z|^2.
    fn inner(&self, b: [T; 2]) -> (T, [T; 2]) {
        let h = self.r[0] * b[0] + self.r[1] * b[1];
        let g = self.s[0] * b[0] + self.s[1] * b[1];
        let (value, z) = trust_region_3(&h, &g);
        let y = |i: usize| {
            let n = &self.n[i];
            (self.zeta[i] + n[0].scale(z[0]) + n[1].scale(z[1]) + n[2].scale(z[2])).norm_sqr()
        };
        (self.p[0] * b[0] + self.p[1] * b[1] + value, [y(0), y(1)])
    }
}

/// The set's coordinates for the form of (w, v, gamma) and the magnitude `scale` of the quadratic
/// over the set; `None` where A = -gamma v v^H is negative semidefinite (the maximum is at most
/// 0).
fn set_coordinates<T: Real>(
    h: &Steering<T>,
    set: &EllipsoidSet<T>,
    w: &Steering<T>,
    v: &Steering<T>,
    gamma: T,
) -> (Option<Coordinates<T>>, T) {
    let alpha2 = dotc(w, w).re;
    let v2 = dotc(v, v).re;
    let reach = dotc(h, h).re.root() + set.m.norm() + set.rho;
    let scale = (alpha2 + gamma * v2) * reach * reach;
    if !(alpha2 > T::zero()) {
        return (None, scale);
    }
    let basis = LeakageBasis::of(w, v, (alpha2, v2));
    let (l1, l2, [x1, x2]) = basis.form(alpha2, gamma).eigen();
    // Coordinates along the eigenvectors v1 = (x1, x2), v2 = (-conj(x2), conj(x1)) of the basis.
    let along = |y: &Steering<T>| {
        let (c1, c2) = basis.coordinates(y);
        [x1.conj() * c1 + x2.conj() * c2, -x2 * c1 + x1 * c2]
    };
    let zeta = along(h);
    let cols: [[Complex<T>; 2]; 3] = core::array::from_fn(|j| along(&set.m.column(j).into_owned()));
    let coords = Coordinates {
        lambda: [l1, l2],
        zeta,
        n: core::array::from_fn(|i| [cols[0][i], cols[1][i], cols[2][i]]),
        r: core::array::from_fn(|i| Matrix3::from_fn(|j, k| (cols[j][i].conj() * cols[k][i]).re)),
        s: core::array::from_fn(|i| Vector3::from_fn(|j, _| (cols[j][i].conj() * zeta[i]).re)),
        p: [zeta[0].norm_sqr(), zeta[1].norm_sqr()],
    };
    (Some(coords), scale)
}

/// An upper bound on max over d in `set` of (h + d)^H (w w^H - gamma v v^H) (h + d), the
/// module's bound (exact when `set.rho` = 0); `scale` is (|w|^2 + gamma |v|^2)(|h| + |M|_F +
/// rho)^2, the magnitude of the quadratic over the set.
pub fn worst_case_leakage_over_set<T: Real>(
    h: &Steering<T>,
    set: &EllipsoidSet<T>,
    w: &Steering<T>,
    v: &Steering<T>,
    gamma: T,
) -> LeakageBound<T> {
    let (coords, scale) = set_coordinates(h, set, w, v, gamma);
    let value = match coords {
        None => T::zero(),
        Some(c) if !(set.rho > T::zero()) => c.inner(c.lambda).0,
        Some(c) => minimise_over_multiplier(&c, set.rho, None),
    };
    LeakageBound { value, scale }
}

/// Whether the bound of [`worst_case_leakage_over_set`] passes the core's test, value +
/// [`LEAKAGE_ROUNDING`] x scale <= `limit`, decided with the evaluations the decision needs: it
/// passes at the first multiplier whose bound does (every multiplier's is a bound), and fails once
/// the maximum over the ellipsoid alone (exact, a lower bound on the maximum over the set) or
/// the convex bound's tangents at the bracket's ends (Danskin's slopes) put its minimum above.
/// The decision equals the full minimisation's but within its tolerance of `limit`.
pub fn certifies_over_set<T: Real>(
    h: &Steering<T>,
    set: &EllipsoidSet<T>,
    w: &Steering<T>,
    v: &Steering<T>,
    gamma: T,
    limit: T,
) -> bool {
    let (coords, scale) = set_coordinates(h, set, w, v, gamma);
    let threshold = limit - T::lit(LEAKAGE_ROUNDING) * scale;
    match coords {
        None => !(T::zero() > threshold),
        Some(c) => {
            let exact = c.inner(c.lambda).0;
            if !(set.rho > T::zero()) || !(exact <= threshold) {
                return exact <= threshold;
            }
            minimise_over_multiplier(&c, set.rho, Some(threshold)) <= threshold
        }
    }
}

/// min over mu > max(lambda_1, 0) of psi(mu) = mu rho^2 + inner(B(mu)), B(mu)'s eigenvalues
/// lambda_i mu / (mu - lambda_i). psi is convex; by Danskin its slope is
/// rho^2 - |r*(mu)|^2 with |r*|^2 = sum_i (lambda_i / (mu - lambda_i))^2 |zeta_i + n_i z*|^2 the
/// residual's maximiser at the inner maximiser z*, decreasing in mu. Its root by the Illinois
/// method on the Moré-Sorensen form 1 / |r*| - 1 / rho (nearly linear), bracketed by mu_lo
/// (1e-9 of the bracket above it, at least 16 epsilons of mu_lo) and
/// mu_lo + max|lambda_i| Y / rho, where |r*| <= rho (Y = |zeta| + |n|_F bounds |zeta + n z|). Every mu is a bound: the least value found. With a
/// `threshold` the search stops once the least value is at most it, or once the tangents of psi
/// at the bracket's ends meet above it (psi is at least their maximum; the value returned is
/// then that meeting point's).
fn minimise_over_multiplier<T: Real>(c: &Coordinates<T>, rho: T, threshold: Option<T>) -> T {
    let zero = T::zero();
    let [l1, l2] = c.lambda;
    let s = l1.abs().at_least(l2.abs());
    let mu_lo = l1.at_least(zero);
    if !(s > zero) {
        // A = 0 in span{w, v}.
        return c.inner(c.lambda).0;
    }
    let norm = |v: &[Complex<T>]| v.iter().fold(zero, |a, x| a + x.norm_sqr()).root();
    let reach = norm(&c.zeta) + (norm(&c.n[0]) + norm(&c.n[1]));
    let width = s * reach / rho * T::lit(1.000_001);
    let mut best = T::max_value().unwrap_or(T::lit(f64::MAX));
    // (psi, the Moré-Sorensen form of its slope, the slope) at mu = mu_lo + x.
    let mut at = |x: T| {
        let mu = mu_lo + x;
        let b = |l: T| l * mu / (mu - l);
        let (value, y) = c.inner([b(l1), b(l2)]);
        let psi = mu * rho * rho + value;
        if psi < best {
            best = psi;
        }
        let r = |l: T, y: T| (l / (mu - l)) * (l / (mu - l)) * y;
        let r2 = r(l1, y[0]) + r(l2, y[1]);
        let form = if r2 > zero {
            T::one() / r2.root() - T::one() / rho
        } else {
            T::one()
        };
        (psi, form, rho * rho - r2, best)
    };
    // Decided: the least bound is at most the threshold, or the tangents at a (slope < 0) and
    // b (slope > 0) meet above it.
    let decided = |least: T, (xa, pa, sa): (T, T, T), (xb, pb, sb): (T, T, T)| {
        let t = threshold?;
        if least <= t {
            return Some(least);
        }
        if sa < zero && sb > zero {
            let x = (pb - pa + sa * xa - sb * xb) / (sa - sb);
            let meet = pa + sa * (x - xa);
            if meet > t {
                return Some(meet);
            }
        }
        None
    };
    // The bracket's left end: 1e-9 of it, but at least 16 epsilons of mu_lo above mu_lo, so
    // mu - lambda_1 is not lost to rounding (in f32, mu_lo + 1e-9 width is mu_lo itself, and
    // B(mu) overflows to infinity).
    let a_min = mu_lo * T::default_epsilon() * T::lit(16.0);
    let (mut a, mut b) = ((width * T::lit(1e-9)).at_least(a_min), width);
    let (mut pa, mut fa, mut sa, _) = at(a);
    if fa >= zero {
        return best;
    }
    let (mut pb, mut fb, mut sb, least) = at(b);
    if let Some(v) = decided(least, (a, pa, sa), (b, pb, sb)) {
        return v;
    }
    let mut side = 0i8;
    for _ in 0..SET_MULTIPLIER_STEPS {
        let x = (a * fb - b * fa) / (fb - fa);
        let x = if x > a && x < b {
            x
        } else {
            (a + b) * T::lit(0.5)
        };
        let (px, fx, sx, least) = at(x);
        if fx >= zero {
            (b, pb, sb) = (x, px, sx);
            fb = fx;
            if side == 1 {
                fa *= T::lit(0.5);
            }
            side = 1;
        } else {
            (a, pa, sa) = (x, px, sx);
            fa = fx;
            if side == -1 {
                fb *= T::lit(0.5);
            }
            side = -1;
        }
        if let Some(v) = decided(least, (a, pa, sa), (b, pb, sb)) {
            return v;
        }
        if b - a <= T::lit(1e-9) * b {
            break;
        }
    }
    best
}

/// The allocation of one slot robust over `set` (the scheme beside the paper's ball): the largest
/// schedule (omega = 0: the ball's search, by bisection over K~ guided by `hint`, the previous
/// slot's K~; with omega > 0 the best objective over the schedules up to the power-feasible K_p)
/// for which one design of the core's family (the ball's design, [`allocate_schedule`]'s, with
/// sigma_h^2 scaled by each of [`SET_FAMILY`] in turn) passes the leakage certificate over the
/// set ([`certifies_over_set`], centred on the predicted channel, with the core's margins) for
/// every served user; K~ = 0 (all power as AN) otherwise. Each design's vectors are checked for
/// C1 and C2 as the ball's are, and C3 over the set alone (not over the member's ball, which
/// only sizes its masks). The problem is prepared once (the family's scales of sigma_h are
/// powers of two, so each member's normalised radius is the one prepared times its scale,
/// exactly). Cost: up to (3 + ceil(log2(K + 1))) x 3 designs and their
/// certificates at omega = 0 (docs/design.md §4, "ISNC-E on the board").
#[inline(never)]
pub fn allocate_over_set<T: Real>(
    problem: &SlotProblem<T>,
    set: &EllipsoidSet<T>,
    hint: Option<usize>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    let mut pre = Prepared::zeroed();
    prepare(problem, &mut pre)?;
    let k_p = pre.power_feasible(problem.params.users.min(K_MAX));
    // In units of |h^| (the certificate's scale in f32), as the prepared problem.
    let unit = set.scaled(T::one() / dotc(&problem.h_be, &problem.h_be).re.root());
    // Every served user's certificate, the user that failed the last failing one first (a
    // design that fails fails there most often; the verdict does not depend on the order).
    let failed_last = core::cell::Cell::new(usize::MAX);
    let passes = |pre: &Prepared<T>, a: &Allocation<T>| {
        let beams = &a.precoders;
        let certifies = |k: usize| {
            certifies_over_set(
                &pre.e,
                &unit,
                &beams.w[k],
                &beams.w_e,
                pre.gamma_core,
                pre.leak_limit,
            )
        };
        let first = failed_last.get();
        if first < problem.params.users && beams.served[first] && !certifies(first) {
            return false;
        }
        pre.order
            .iter()
            .rev()
            .copied()
            .filter(|&k| k < problem.params.users && k != first && beams.served[k])
            .all(|k| {
                let ok = certifies(k);
                if !ok {
                    failed_last.set(k);
                }
                ok
            })
    };
    let sigma = pre.sigma;
    let member = |pre: &mut Prepared<T>, i: usize| {
        pre.sigma = sigma * T::lit(SET_FAMILY[i]).root();
        pre.reach2 = (T::one() + pre.sigma) * (T::one() + pre.sigma);
    };
    // The first member of the family whose design of schedule k passes: its index and AN power,
    // the schedule in `sched`, the beams in `out` (the trial's buffer: only the best's
    // schedule is kept, and its beams are built again at the end, so no second allocation is
    // on the stack).
    let trial = |pre: &mut Prepared<T>,
                 k: usize,
                 sched: &mut Schedule<T>,
                 out: &mut Allocation<T>|
     -> Result<Option<(usize, T)>, Error> {
        for i in 0..SET_FAMILY.len() {
            member(pre, i);
            if let Some(p_e) = robust_schedule(pre, &problem.h, k, sched) {
                if materialize::<T, false>(problem, pre, sched, p_e, out)? && passes(pre, out) {
                    return Ok(Some((i, p_e)));
                }
            }
        }
        Ok(None)
    };
    jam_only(problem, &pre, out)?;
    let jam = out.objective;
    // The best design so far: its buffer in `bufs`, its member and AN power.
    let mut bufs = [Schedule::zeroed(), Schedule::zeroed()];
    let mut best: Option<(usize, usize, T)> = None;
    if problem.omega <= T::zero() {
        // The objective is K~ / K: the largest schedule with a design, by the ball's guided
        // bisection (feasibility is nearly monotone in K~). Over 0..=K, not 0..=K_p: measured,
        // the other midpoints serve 0.08 % fewer users on `paper` (the designs above K_p fail
        // at their power test, before any certificate).
        let mut failed = None;
        largest_guided(problem.params.users + 1, hint, |k| {
            let b = best.map_or(0, |(b, _, _)| 1 - b);
            match trial(&mut pre, k, &mut bufs[b], out) {
                Ok(Some((i, p_e))) => {
                    best = Some((b, i, p_e));
                    true
                }
                Ok(None) => false,
                Err(e) => {
                    failed = Some(e);
                    false
                }
            }
        });
        if let Some(e) = failed {
            return Err(e);
        }
    } else {
        // The best objective over the schedules (the first of equals), if it is at least the
        // all-AN one.
        let mut top = jam;
        for k in 1..=k_p {
            let b = best.map_or(0, |(b, _, _)| 1 - b);
            if let Some((i, p_e)) = trial(&mut pre, k, &mut bufs[b], out)? {
                if out.objective > top || best.is_none() && out.objective >= top {
                    best = Some((b, i, p_e));
                    top = out.objective;
                }
            }
        }
    }
    // The best design's beams again (the same arithmetic, so the same allocation), or all AN.
    let rebuilt = match best {
        Some((b, i, p_e)) => {
            member(&mut pre, i);
            materialize::<T, false>(problem, &pre, &bufs[b], p_e, out)?
        }
        None => false,
    };
    if !rebuilt {
        pre.sigma = sigma;
        jam_only(problem, &pre, out)?;
    }
    out.order = pre.order;
    Ok(())
}
