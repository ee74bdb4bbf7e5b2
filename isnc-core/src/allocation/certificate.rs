//! The robust leakage certificate of C3 (S-lemma dual bound, exact for one ball).

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The triangular factorisations read most clearly with row and column indices.
#![allow(clippy::needless_range_loop)]

use super::*;

/// An upper bound on max over |d| <= sigma of (h + d)^H (w w^H - gamma v v^H) (h + d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeakageBound<T> {
    /// The bound phi(mu) at the mu found (a valid upper bound for any mu; near the minimum).
    pub value: T,
    /// Magnitude of the quadratic over the ball, (|w|^2 + gamma |v|^2)(|h| + sigma)^2: the scale
    /// of rounding errors in `value`.
    pub scale: T,
}

/// The dual (S-lemma) bound of the robust leakage constraint C3 for one user:
/// max_{|d| <= sigma} (h + d)^H A (h + d), A = w w^H - gamma v v^H, with w = w_k, v = w_e.
///
/// A has rank <= 2: in the orthonormal basis q1 = w/|w|, q2 ∝ v - q1 (q1^H v) it is the 2 x 2
/// matrix B = [[|w|^2 - gamma |b1|^2, -gamma b1 b2], [-gamma b2 conj(b1), -gamma b2^2]]
/// (b1 = q1^H v, b2 = |v - q1 b1|), with eigenvalues lambda_1 >= 0 >= lambda_2
/// (lambda_1 lambda_2 = -gamma |w|^2 b2^2). With zeta_i the coordinates of h along the
/// eigenvectors, the bound is phi(mu) = mu sigma^2 + sum_i |zeta_i|^2 lambda_i mu / (mu - lambda_i)
/// for mu > max(lambda_1, 0); its minimum over mu is the exact maximum (trust-region duality).
/// phi'(mu) = sigma^2 - sum_i |zeta_i|^2 lambda_i^2 / (mu - lambda_i)^2 is increasing; its root is
/// found by safeguarded Newton steps on the Moré-Sorensen form of the secular equation.
pub fn worst_case_leakage<T: Real>(
    h: &Steering<T>,
    sigma: T,
    w: &Steering<T>,
    v: &Steering<T>,
    gamma: T,
) -> LeakageBound<T> {
    let zero = T::zero();
    let alpha2 = dotc(w, w).re;
    let v2 = dotc(v, v).re;
    let reach = dotc(h, h).re.root() + sigma;
    let scale = (alpha2 + gamma * v2) * reach * reach;
    if alpha2 <= zero {
        // A = -gamma v v^H is negative semidefinite: the maximum is at most 0.
        return LeakageBound { value: zero, scale };
    }
    let basis = LeakageBasis::of(w, v, (alpha2, v2));
    let (eta1, eta2) = basis.coordinates(h);
    in_basis(
        alpha2,
        (basis.b1, basis.b2),
        (eta1, eta2),
        (sigma, gamma),
        scale,
    )
}

/// The orthonormal basis of span{w, v} in which A = w w^H - gamma v v^H is 2 x 2: q1 = w / |w|,
/// q2 = r / b2 with r = v - q1 b1, b1 = q1^H v, b2 = |r| (so v = b1 q1 + b2 q2); b2 = 0 (no q2)
/// where v is parallel to w to 1e-12.
pub(super) struct LeakageBasis<T: Real> {
    q1: Steering<T>,
    r: Steering<T>,
    /// q1^H v.
    pub(super) b1: Complex<T>,
    /// |v - q1 b1| (0 without q2).
    pub(super) b2: T,
}

impl<T: Real> LeakageBasis<T> {
    /// The basis for w and v with |w|^2 = `alpha2` > 0 and |v|^2 = `v2`.
    pub(super) fn of(w: &Steering<T>, v: &Steering<T>, (alpha2, v2): (T, T)) -> Self {
        let q1 = scaled(w, T::one() / alpha2.root());
        let b1 = dotc(&q1, v);
        let mut r = *v;
        axpy(&mut r, &q1, -b1);
        let b2 = dotc(&r, &r).re.root();
        let b2 = if b2 > T::lit(1e-12) * v2.root() {
            b2
        } else {
            T::zero()
        };
        Self { q1, r, b1, b2 }
    }

    /// The coordinates (q1^H y, q2^H y) of `y`.
    pub(super) fn coordinates(&self, y: &Steering<T>) -> (Complex<T>, Complex<T>) {
        let c2 = if self.b2 > T::zero() {
            dotc(&self.r, y).unscale(self.b2)
        } else {
            Complex::new(T::zero(), T::zero())
        };
        (dotc(&self.q1, y), c2)
    }

    /// A = w w^H - gamma v v^H in the basis, for |w|^2 = `alpha2`.
    pub(super) fn form(&self, alpha2: T, gamma: T) -> Hermitian2<T> {
        Hermitian2::leakage(alpha2, (self.b1, self.b2), gamma)
    }
}

/// The inner products of one beam w with the AN beam v and the wiretap direction h that
/// [`leakage_from_products`] reads: |w|^2, w^H v, w^H h.
#[derive(Debug, Clone, Copy)]
pub(super) struct BeamProducts<T: Real> {
    pub(super) w2: T,
    pub(super) wv: Complex<T>,
    pub(super) wh: Complex<T>,
}

/// [`worst_case_leakage`] from inner products, 3 per beam ([`BeamProducts`]) with |v|^2, v^H h
/// and |h| shared by every beam (its 7 per beam and two vector operations): in its basis,
/// b1 = w^H v / |w|, b2^2 = |v|^2 - |b1|^2, eta1 = w^H h / |w| and eta2 = (v^H h - conj(b1)
/// eta1) / b2. `None` where the subtraction for b2^2 would cancel (b2^2 < |v|^2 / 2, w far from
/// orthogonal to v): the caller takes the vector form then.
pub(super) fn leakage_from_products<T: Real>(
    w: &BeamProducts<T>,
    (v2, vh, h_norm): (T, Complex<T>, T),
    sigma: T,
    gamma: T,
) -> Option<LeakageBound<T>> {
    let zero = T::zero();
    let reach = h_norm + sigma;
    let scale = (w.w2 + gamma * v2) * reach * reach;
    if w.w2 <= zero {
        return Some(LeakageBound { value: zero, scale });
    }
    let alpha = w.w2.root();
    let b1 = w.wv.unscale(alpha);
    let b2_sq = v2 - b1.norm_sqr();
    if !(b2_sq >= v2 * T::lit(0.5)) {
        return None;
    }
    let b2 = b2_sq.root();
    let eta1 = w.wh.unscale(alpha);
    let eta2 = (vh - b1.conj() * eta1).unscale(b2);
    Some(in_basis(
        w.w2,
        (b1, b2),
        (eta1, eta2),
        (sigma, gamma),
        scale,
    ))
}

/// The bound for |w|^2 = `alpha2` in the basis (q1, q2) of [`worst_case_leakage`]: v = b1 q1 +
/// b2 q2, h's coordinates (eta1, eta2).
fn in_basis<T: Real>(
    alpha2: T,
    (b1, b2): (Complex<T>, T),
    (eta1, eta2): (Complex<T>, Complex<T>),
    (sigma, gamma): (T, T),
    scale: T,
) -> LeakageBound<T> {
    let b = Hermitian2::leakage(alpha2, (b1, b2), gamma);
    LeakageBound {
        value: b.trust_region_max(eta1, eta2, sigma),
        scale,
    }
}

/// The root of q(t) = 1 / sqrt(S(t)) - `inv_r` on (lo, hi), S(t) = sum_i c_i / (t + d_i)^2 a
/// secular function whose `terms(t)` are (S(t), sum_i c_i / (t + d_i)^3), by safeguarded Newton
/// steps on this Moré-Sorensen form (increasing and concave, so Newton from the left of the root
/// climbs monotonically; a step out of the bracket bisects it geometrically), from `t`, for at
/// most `steps` steps, stopping at a relative step `stop` or a bracket of relative width
/// `bracket`. The iterate and the bracket's upper end (where q >= 0).
#[inline(always)]
pub(super) fn secular_newton<T: Real>(
    terms: impl Fn(T) -> (T, T),
    inv_r: T,
    mut t: T,
    (mut lo, mut hi): (T, T),
    (steps, stop, bracket): (usize, T, T),
) -> (T, T) {
    let zero = T::zero();
    for _ in 0..steps {
        let (s_sum, s_der) = terms(t);
        let root = s_sum.root();
        let q = T::one() / root - inv_r;
        if q >= zero {
            if t < hi {
                hi = t;
            }
        } else if t > lo {
            lo = t;
        }
        // q'(t) = S^{-3/2} sum_i c_i / (t + d_i)^3
        let dq = s_der / (s_sum * root);
        let step = if dq > zero { t - q / dq } else { hi };
        let next = if step > lo && step < hi {
            step
        } else {
            (lo * hi).root()
        };
        let done = (next - t).abs() <= stop * next || hi - lo <= bracket * hi;
        t = next;
        if done {
            break;
        }
    }
    (t, hi)
}

/// A 2 x 2 Hermitian matrix B = [[b11, b12], [conj(b12), b22]] with det(B) = `det` <= 0 given
/// separately (the callers know it in a form without cancellation).
#[derive(Debug, Clone, Copy)]
pub(super) struct Hermitian2<T: Real> {
    pub(super) b11: T,
    pub(super) b12: Complex<T>,
    pub(super) b22: T,
    pub(super) det: T,
}

/// [`Hermitian2::trust_region_argmax`]: the bound and, where the dual has an interior minimum, what
/// gives the point z* = mu (mu I - B)^{-1} eta at its mu ([`Maximiser::point`]: the maximiser for
/// the exact mu; for the mu found, the point whose value the bound is, up to the Newton
/// tolerance).
#[derive(Debug, Clone, Copy)]
pub(super) struct TrustRegion<T: Real> {
    /// The bound phi(mu), as [`Hermitian2::trust_region_max`] returns it.
    pub(super) value: T,
    /// `None` in the hard case (mu at lambda_1, the maximiser not unique).
    pub(super) maximiser: Option<Maximiser<T>>,
}

/// The maximiser of [`TrustRegion`] in B's eigenbasis, formed only where it is read.
#[derive(Debug, Clone, Copy)]
pub(super) struct Maximiser<T: Real> {
    /// v1 = (x1, x2), the eigenvector of lambda_1 (v2 = (-conj(x2), conj(x1))).
    x: [Complex<T>; 2],
    /// The coordinates zeta_i of eta along v_i.
    zeta: [Complex<T>; 2],
    /// mu / (mu - lambda_i).
    ratio: [T; 2],
}

impl<T: Real> Maximiser<T> {
    /// z* = sum_i zeta_i mu / (mu - lambda_i) v_i.
    pub(super) fn point(&self) -> [Complex<T>; 2] {
        let [x1, x2] = self.x;
        let (s1, s2) = (
            self.zeta[0].scale(self.ratio[0]),
            self.zeta[1].scale(self.ratio[1]),
        );
        [x1 * s1 - x2.conj() * s2, x2 * s1 + x1.conj() * s2]
    }
}

impl<T: Real> Hermitian2<T> {
    /// A = w w^H - gamma v v^H in the basis (q1, q2) of [`LeakageBasis`] (|w|^2 = `alpha2`,
    /// v = b1 q1 + b2 q2): [[alpha2 - gamma |b1|^2, -gamma b1 b2], [., -gamma b2^2]], det =
    /// -gamma alpha2 b2^2.
    #[inline(always)]
    pub(super) fn leakage(alpha2: T, (b1, b2): (Complex<T>, T), gamma: T) -> Self {
        Self {
            b11: alpha2 - gamma * b1.norm_sqr(),
            b12: b1 * (-gamma * b2),
            b22: -gamma * b2 * b2,
            det: -gamma * alpha2 * b2 * b2,
        }
    }

    /// The eigenvalues lambda_1 >= lambda_2 and the unit eigenvector v1 = (x1, x2) of lambda_1
    /// (v2 = (-conj(x2), conj(x1))): lambda = m +- sqrt(dd^2 + |b12|^2), m = (b11 + b22) / 2,
    /// dd = (b11 - b22) / 2, the smaller-magnitude one as det / the larger (no cancellation).
    #[inline(always)]
    pub(super) fn eigen(&self) -> (T, T, [Complex<T>; 2]) {
        let zero = T::zero();
        let (b11, b12, b22, det) = (self.b11, self.b12, self.b22, self.det);
        let half = T::lit(0.5);
        let m = (b11 + b22) * half;
        let dd = (b11 - b22) * half;
        let delta = (dd * dd + b12.norm_sqr()).root();
        let (l1, l2) = if m >= zero {
            let l1 = m + delta;
            (l1, if l1 > zero { det / l1 } else { zero })
        } else {
            let l2 = m - delta;
            (det / l2, l2)
        };
        // Eigenvector of lambda_1: the larger of (b12, l1 - b11) and (l1 - b22, conj(b12)).
        let c = |x: T| Complex::new(x, zero);
        let (a1, a2) = (b12, c(l1 - b11));
        let (c1, c2) = (c(l1 - b22), b12.conj());
        let na = a1.norm_sqr() + a2.norm_sqr();
        let nc = c1.norm_sqr() + c2.norm_sqr();
        let (y1, y2, n) = if na >= nc { (a1, a2, na) } else { (c1, c2, nc) };
        let x = if n > zero {
            let s = n.root();
            [y1.unscale(s), y2.unscale(s)]
        } else {
            [c(T::one()), c(zero)]
        };
        (l1, l2, x)
    }

    /// max_{|d| <= sigma} (z + d)^H B (z + d) for z = (z1, z2), from the dual (see
    /// [`worst_case_leakage`]): the minimum over mu of phi(mu), or an upper bound near it.
    pub(super) fn trust_region_max(&self, eta1: Complex<T>, eta2: Complex<T>, sigma: T) -> T {
        self.trust_region_argmax(eta1, eta2, sigma).value
    }

    /// [`Hermitian2::trust_region_max`] with its maximiser (Danskin: the derivative of the
    /// bound along a change dB of B is z*^H dB z*, see `Schedule::leakage_slope`). Inlined: a
    /// caller that reads only the value computes nothing more.
    #[inline(always)]
    pub(super) fn trust_region_argmax(
        &self,
        eta1: Complex<T>,
        eta2: Complex<T>,
        sigma: T,
    ) -> TrustRegion<T> {
        let zero = T::zero();
        let hard = |value: T| TrustRegion {
            value,
            maximiser: None,
        };
        let (l1, l2, [x1, x2]) = self.eigen();
        let zeta1 = x1.conj() * eta1 + x2.conj() * eta2;
        let zeta2 = -x2 * eta1 + x1 * eta2;
        let (p1, p2) = (zeta1.norm_sqr(), zeta2.norm_sqr());
        let s2 = sigma * sigma;
        if s2 <= zero {
            // The ball is the point eta.
            return TrustRegion {
                value: p1 * l1 + p2 * l2,
                maximiser: Some(Maximiser {
                    x: [x1, x2],
                    zeta: [zeta1, zeta2],
                    ratio: [T::one(), T::one()],
                }),
            };
        }
        let term = |p: T, l: T, mu: T| {
            if l == zero {
                zero
            } else {
                p * l * mu / (mu - l)
            }
        };
        let phi = |mu: T| mu * s2 + term(p1, l1, mu) + term(p2, l2, mu);
        let slope = |mu: T| {
            let d1 = if l1 == zero { zero } else { l1 / (mu - l1) };
            let d2 = if l2 == zero { zero } else { l2 / (mu - l2) };
            s2 - p1 * d1 * d1 - p2 * d2 * d2
        };
        // `Real::at_least` and comparisons, not libm's `fmaxf`/`fminf` (the Cortex-M4F has no FP
        // min/max instruction); a NaN propagates to the bound, which every acceptance test rejects.
        let mu_lo = l1.at_least(zero);
        // Every mu - lambda_i >= t, so slope(mu_lo + t) >= 0 for t >= sqrt(sum p_i lambda_i^2) / sigma.
        let t_hi = (p1 * l1 * l1 + p2 * l2 * l2).root() / sigma;
        if t_hi <= zero {
            return hard(phi(mu_lo));
        }
        // Root of phi' by safeguarded Newton on the Moré-Sorensen form
        // q(t) = 1/sqrt(S(t)) - 1/sigma, S(t) = sum_i p_i lambda_i^2 / (t + mu_lo - lambda_i)^2:
        // increasing and concave, so Newton from the left climbs monotonically to the root.
        let hi = t_hi * T::lit(1.000_001);
        let lo = t_hi * T::lit(1e-9);
        if slope(mu_lo + lo) >= zero {
            return hard(phi(mu_lo + lo));
        }
        let inv_sigma = T::one() / sigma;
        // Start at the largest one-term root, t_i = sqrt(p_i) |lambda_i| / sigma - (mu_lo - lambda_i):
        // every term is at most S, so S(t_i) >= sigma^2 there and t_i is left of the root (exact
        // when one term dominates).
        let mut t = lo;
        for (p, l) in [(p1, l1), (p2, l2)] {
            let ti = p.root() * l.abs() * inv_sigma - (mu_lo - l);
            if ti > t && ti < hi {
                t = ti;
            }
        }
        let terms = |t: T| {
            let (mut s_sum, mut s_der) = (zero, zero);
            for (p, l) in [(p1, l1), (p2, l2)] {
                if l != zero {
                    let den = t + mu_lo - l;
                    let c = p * l * l / (den * den);
                    s_sum += c;
                    s_der += c / den;
                }
            }
            (s_sum, s_der)
        };
        // Newton climbs to the root from the left and converges quadratically, so after a
        // relative step of NEWTON_STOP the iterate is within ~NEWTON_STOP^2 of the root; phi
        // is flat (quadratic) at its minimum, which leaves ~1e-12 of the bound. Any mu is an
        // upper bound: stopping early is conservative, never unsafe.
        let (t, hi) = secular_newton(
            terms,
            inv_sigma,
            t,
            (t, hi),
            (NEWTON_STEPS, T::lit(NEWTON_STOP), T::lit(1e-7)),
        );
        let (at_t, at_hi) = (phi(mu_lo + t), phi(mu_lo + hi));
        let (value, t) = if at_hi < at_t { (at_hi, hi) } else { (at_t, t) };
        // mu - lambda_i = t + mu_lo - lambda_i >= t > 0.
        let mu = mu_lo + t;
        TrustRegion {
            value,
            maximiser: Some(Maximiser {
                x: [x1, x2],
                zeta: [zeta1, zeta2],
                ratio: [mu / (t + mu_lo - l1), mu / (t + mu_lo - l2)],
            }),
        }
    }
}
