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
/// The scales of sigma_h^2 of the core's designs tried against the set ([`allocate_over_set`]).
pub const SET_FAMILY: [f64; 5] = [0.0, 1.0 / 64.0, 1.0 / 16.0, 0.25, 1.0];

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
        let jac = crate::channel::los_jacobian(beta0, q_b, q_e)?;
        let l = crate::linalg::cholesky(c_pos)
            .ok_or(Error::NotPositiveDefinite {
                what: "the predicted position covariance",
            })?
            .l();
        let h = crate::channel::los(beta0, q_b, q_e)?;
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
    let eig = h.symmetric_eigen();
    let lambda = eig.eigenvalues;
    let gp = eig.eigenvectors.transpose() * g;
    let p = gp.component_mul(&gp);
    let tau_lo = lambda.max().at_least(zero);
    let gn = p.sum().root();
    // The maximiser z(tau) = (tau I - H)^{-1} g (on the sphere at the root; for the hard case
    // and g = 0 its part along the top eigenvector is left out, and the value stays a bound).
    let point = |t: T| {
        let c = Vector3::from_fn(|i, _| gp[i] / (t + tau_lo - lambda[i]));
        eig.eigenvectors * c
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
    let zero = T::zero();
    let alpha2 = dotc(w, w).re;
    let v2 = dotc(v, v).re;
    let reach = dotc(h, h).re.root() + set.m.norm() + set.rho;
    let scale = (alpha2 + gamma * v2) * reach * reach;
    if !(alpha2 > zero) {
        // A = -gamma v v^H is negative semidefinite: the maximum is at most 0.
        return LeakageBound { value: zero, scale };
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
    let value = if !(set.rho > zero) {
        coords.inner(coords.lambda).0
    } else {
        minimise_over_multiplier(&coords, set.rho)
    };
    LeakageBound { value, scale }
}

/// min over mu > max(lambda_1, 0) of psi(mu) = mu rho^2 + inner(B(mu)), B(mu)'s eigenvalues
/// lambda_i mu / (mu - lambda_i). psi is convex; by Danskin its slope is
/// rho^2 - |r*(mu)|^2 with |r*|^2 = sum_i (lambda_i / (mu - lambda_i))^2 |zeta_i + n_i z*|^2 the
/// residual's maximiser at the inner maximiser z*, decreasing in mu. Its root by the Illinois
/// method on the Moré-Sorensen form 1 / |r*| - 1 / rho (nearly linear), bracketed by
/// mu_lo (1e-9 of the bracket above it) and mu_lo + max|lambda_i| Y / rho, where |r*| <= rho
/// (Y = |zeta| + |n|_F bounds |zeta + n z|). Every mu is a bound: the least value found.
fn minimise_over_multiplier<T: Real>(c: &Coordinates<T>, rho: T) -> T {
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
    // (psi, the Moré-Sorensen form of its slope) at mu = mu_lo + x.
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
        (
            psi,
            if r2 > zero {
                T::one() / r2.root() - T::one() / rho
            } else {
                T::one()
            },
        )
    };
    let (mut a, mut b) = (width * T::lit(1e-9), width);
    let (_, mut fa) = at(a);
    if fa >= zero {
        return best;
    }
    let (_, mut fb) = at(b);
    let mut side = 0i8;
    for _ in 0..SET_MULTIPLIER_STEPS {
        let x = (a * fb - b * fa) / (fb - fa);
        let x = if x > a && x < b {
            x
        } else {
            (a + b) * T::lit(0.5)
        };
        let (_, fx) = at(x);
        if fx >= zero {
            b = x;
            fb = fx;
            if side == 1 {
                fa *= T::lit(0.5);
            }
            side = 1;
        } else {
            a = x;
            fa = fx;
            if side == -1 {
                fb *= T::lit(0.5);
            }
            side = -1;
        }
        if b - a <= T::lit(1e-9) * b {
            break;
        }
    }
    best
}

/// The allocation of one slot robust over `set` (the scheme beside the paper's ball): the largest
/// schedule (omega = 0, by bisection over K~; with omega > 0 the best objective over every
/// schedule) for which one design of the core's family, [`allocate_schedule`] with sigma_h^2
/// scaled by each of [`SET_FAMILY`] in turn, passes the leakage certificate over the set
/// ([`worst_case_leakage_over_set`], centred on the predicted channel, with the core's margins)
/// for every served user; K~ = 0 (all power as AN) otherwise. Each design already meets C1, C2
/// and its own ball, so only C3 over the set is checked. Cost: up to ceil(log2(K + 1)) x 5
/// designs and their certificates at omega = 0, far above the slot's budget on the board
/// (docs/design.md §4).
#[inline(never)]
pub fn allocate_over_set<T: Real>(
    problem: &SlotProblem<T>,
    set: &EllipsoidSet<T>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    problem.validate()?;
    // In units of |h^| (the certificate's scale in f32).
    let hn = dotc(&problem.h_be, &problem.h_be).re.root();
    let inv = T::one() / hn;
    let h = scaled(&problem.h_be, inv);
    let unit = EllipsoidSet {
        m: set.m * Complex::new(inv, T::zero()),
        rho: set.rho * inv,
    };
    let gamma = leakage_target(&problem.params) * (T::one() - T::lit(LEAKAGE_MARGIN));
    let limit = gamma * problem.params.noise_eve / (T::lit(M_E as f64) * hn * hn);
    let passes = |a: &Allocation<T>| {
        let pre = &a.precoders;
        (0..problem.params.users)
            .filter(|&k| pre.served[k])
            .all(|k| {
                let b = worst_case_leakage_over_set(&h, &unit, &pre.w[k], &pre.w_e, gamma);
                b.value + T::lit(LEAKAGE_ROUNDING) * b.scale <= limit
            })
    };
    // The first design of the family that passes for schedule k.
    let design = |k: usize| -> Result<Option<Allocation<T>>, Error> {
        for s in SET_FAMILY {
            let mut scaled_problem = *problem;
            scaled_problem.sigma_h2 = problem.sigma_h2 * T::lit(s);
            if let Some(a) = allocate_schedule(&scaled_problem, k)? {
                if passes(&a) {
                    return Ok(Some(a));
                }
            }
        }
        Ok(None)
    };
    let mut best: Option<Allocation<T>> = None;
    if problem.omega <= T::zero() {
        // The objective is K~ / K: the largest schedule with a design, by bisection (as the
        // ball's search: feasibility is nearly monotone in K~).
        let (mut lo, mut hi) = (0, problem.params.users);
        while lo < hi {
            let mid = (lo + hi).div_ceil(2);
            match design(mid)? {
                Some(a) => {
                    best = Some(a);
                    lo = mid;
                }
                None => hi = mid - 1,
            }
        }
    } else {
        for k in 1..=problem.params.users {
            if let Some(a) = design(k)? {
                if best.as_ref().is_none_or(|b| a.objective > b.objective) {
                    best = Some(a);
                }
            }
        }
    }
    let jam = allocate_schedule(problem, 0)?.ok_or(Error::NoSolution {
        what: "the all-AN allocation",
    })?;
    *out = match best {
        Some(b) if b.objective >= jam.objective => b,
        _ => jam,
    };
    Ok(())
}
