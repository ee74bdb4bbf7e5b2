//! The navigation problem of one slot in acceleration coordinates: the C2/C3 box, the C4
//! half-space choice (eq. NavProblemFormulationII's collision constraint, module docs of
//! [`super`]) and the exact strict solution (projection onto box ∩ ball).

use super::{HalfSpace, NavConfig};
use crate::params::Params;
use crate::state::OwnState;
use crate::{Real, L_MAX};
use nalgebra::Vector3;

/// Penalty kinks per axis: two C3 bounds and at most one C4 bound per look-ahead step.
const KINKS: usize = 3 * L_MAX;

/// One L1 penalty kink on an acceleration component: `weight * (at - a)^+` (a lower bound) or
/// `weight * (a - at)^+` (an upper bound), in metres of objective.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kink<T> {
    at: T,
    weight: T,
    lower: bool,
}

impl<T: Real> Kink<T> {
    fn penalty(&self, a: T) -> T {
        let gap = if self.lower { self.at - a } else { a - self.at };
        self.weight * gap.at_least(T::zero())
    }
}

/// Everything the two problems know about one axis of the acceleration.
#[derive(Debug, Clone)]
pub(super) struct Axis<T> {
    /// Strict box C2 ∩ C3 ∩ C4 on this component.
    pub lo: T,
    pub hi: T,
    /// C2 alone (the fallback's hard bound): |a_i| <= a_max.
    pub a_max: T,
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

    /// Adds a kink. Never full: an axis gets at most three kinks per look-ahead step (its two
    /// C3 bounds and at most one C4 bound) and a problem has at most L_MAX steps, so KINKS
    /// entries always suffice.
    fn push(&mut self, kink: Kink<T>) {
        let pushed = self.kinks.push(kink);
        debug_assert!(pushed.is_ok(), "more penalty kinks than L_MAX allows");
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

    pub(super) fn clip_c2(&self, x: T) -> T {
        x.at_least(-self.a_max).at_most(self.a_max)
    }

    /// Phi_i(x): the sum of the kinks' penalties.
    pub(super) fn penalty(&self, x: T) -> T {
        self.kinks
            .iter()
            .fold(T::zero(), |acc, k| acc + k.penalty(x))
    }

    /// argmin_x (x - m)^2 / (2 gamma) + Phi_i(x) over |x| <= a_max, exactly: the solution of
    /// m in x + gamma dPhi_i(x) (monotone in x), found by one scan over the sorted kinks, then
    /// clipped (exact in one dimension). Also returns the branch: `Some(slope)` when the
    /// solution is m - gamma slope strictly inside C2 (Phi_i differentiable there with that
    /// slope), `None` when it sits at a kink or a C2 bound.
    pub(super) fn prox(&self, m: T, gamma: T) -> (T, Option<T>) {
        let mut slope = self.slope0;
        let free = |x: T, slope: T| {
            if x < -self.a_max || x > self.a_max {
                (self.clip_c2(x), None)
            } else {
                (x, Some(slope))
            }
        };
        for k in self.kinks.iter() {
            if m < k.at + gamma * slope {
                return free(m - gamma * slope, slope);
            }
            slope += k.weight;
            if m <= k.at + gamma * slope {
                return (self.clip_c2(k.at), None);
            }
        }
        free(m - gamma * slope, slope)
    }
}

/// Clip each component of `x` to [lo, hi].
pub(super) fn clip<T: Real>(x: &Vector3<T>, lo: &Vector3<T>, hi: &Vector3<T>) -> Vector3<T> {
    Vector3::from_fn(|i, _| x[i].at_least(lo[i]).at_most(hi[i]))
}
/// The navigation problem of one slot in acceleration coordinates.
pub(super) struct Problem<T> {
    /// alpha = delta^2 / 2: q_b\[n\] = q_b\[n-1\] + v delta + alpha a.
    pub alpha: T,
    /// Unconstrained optimum a*.
    pub a_star: Vector3<T>,
    /// Ball C1: ||a - c|| <= r.
    pub c: Vector3<T>,
    pub r2: T,
    /// Per axis: the box C2 ∩ C3 (`lo`, `hi`) and the fallback's penalty kinks (C3 and the
    /// C4 half-spaces of [`Problem::coasting_choice`]).
    pub axes: [Axis<T>; 3],
    /// Look-ahead L.
    steps: usize,
    /// Per step: the coasting separation q_b\[n+l\](a = 0) - q_e\[n+l|n-1\] and c_l.
    sep: [Vector3<T>; L_MAX],
    cl: [T; L_MAX],
    d_min: T,
}

/// The strict problem's solution under a C4 choice.
pub(super) struct Strict<T> {
    /// The acceleration (the projection of a* onto the box ∩ ball).
    pub a: Vector3<T>,
    /// The half-space per look-ahead step.
    pub choice: [HalfSpace; L_MAX],
}

impl<T: Real> Problem<T> {
    /// The problem's own part: a*, the ball C1 and the box C2, with `steps` look-ahead steps
    /// (at most L_MAX) whose C3 and C4 [`Problem::constrain`] adds. Two steps, so that the
    /// caller's problem (~1.1 KiB, the kinks) is filled where it lives, not built in a local
    /// and copied out.
    pub fn new(
        params: &Params<T>,
        own: &OwnState<T>,
        destination: &Vector3<T>,
        steps: usize,
    ) -> Self {
        let dt = params.slot_s;
        let alpha = dt * dt * T::lit(0.5);
        let r = params.v_max / dt;
        Self {
            alpha,
            a_star: (destination - own.q - own.v * dt) / alpha,
            c: -own.v / dt,
            r2: r * r,
            axes: [
                Axis::new(params.a_max.x),
                Axis::new(params.a_max.y),
                Axis::new(params.a_max.z),
            ],
            steps: steps.min(L_MAX),
            sep: [Vector3::zeros(); L_MAX],
            cl: [T::one(); L_MAX],
            d_min: params.d_min,
        }
    }

    /// Adds C3 (the box, and the fallback's penalty kinks) and the fallback's C4 kinks of the
    /// look-ahead steps, q_e\[n+l|n-1\] = `eve[l]` for l < [`Problem::steps`], and sorts the
    /// kinks ([`Problem::add_constraints`], then [`Problem::sort_kinks`]; the tests' problem).
    #[cfg(test)]
    pub fn constrain(
        &mut self,
        params: &Params<T>,
        own: &OwnState<T>,
        eve: &[Vector3<T>],
        config: &NavConfig<T>,
    ) {
        self.add_constraints(params, own, eve, config);
        self.sort_kinks();
    }

    /// [`Problem::constrain`] without sorting the kinks: the strict problem reads the box and
    /// the separations only, so the plan sorts them ([`Problem::sort_kinks`]) when the strict
    /// problem failed and the penalized one needs them (the sort was ~2 100 instructions per
    /// slot at L = 5 on the Cortex-M4F, most slots' plan is strict).
    pub(super) fn add_constraints(
        &mut self,
        params: &Params<T>,
        own: &OwnState<T>,
        eve: &[Vector3<T>],
        config: &NavConfig<T>,
    ) {
        let dt = params.slot_s;
        let half = T::lit(0.5);
        for (l, q_e) in eve.iter().enumerate().take(self.steps) {
            let t = T::lit((l + 1) as f64) * dt;
            let cl = t * t * half;
            // Position with zero acceleration; q_b[n+l] = coast + cl a.
            let coast = own.q + own.v * t;
            for (i, axis) in self.axes.iter_mut().enumerate() {
                let lo = (params.q_min[i] - coast[i]) / cl;
                let hi = (params.q_max[i] - coast[i]) / cl;
                axis.lo = axis.lo.at_least(lo);
                axis.hi = axis.hi.at_most(hi);
                let weight = config.omega_c3 * cl;
                axis.push(Kink {
                    at: lo,
                    weight,
                    lower: true,
                });
                axis.push(Kink {
                    at: hi,
                    weight,
                    lower: false,
                });
            }
            self.sep[l] = coast - q_e;
            self.cl[l] = cl;
        }
        // The fallback penalizes the violation of the coasting choice (the half-space least
        // violated at zero acceleration, module docs).
        let weight_c4 = config.omega_c4;
        for l in 0..self.steps {
            let (axis, at, lower) = self.c4_bound(l, self.coasting_choice(l));
            let weight = weight_c4 * self.cl[l];
            self.axes[axis].push(Kink { at, weight, lower });
        }
    }

    /// Sorts every axis's penalty kinks and sets its left slope: what the penalized problem's
    /// prox and objective read (after [`Problem::add_constraints`]).
    pub(super) fn sort_kinks(&mut self) {
        for axis in self.axes.iter_mut() {
            axis.finish();
        }
    }

    /// Look-ahead L.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// docs/design.md §3's half-space of step `l`: the axis and sign of the largest coasting
    /// separation (first axis on ties, + for a zero separation).
    pub fn coasting_choice(&self, l: usize) -> HalfSpace {
        let sep = &self.sep[l];
        let axis = sep.iamax();
        HalfSpace {
            axis,
            positive: sep[axis] >= T::zero(),
        }
    }

    /// The C4 half-space `h` of step `l` as a bound on one acceleration component:
    /// (axis, bound, is a lower bound). s (coast_k + c_l a_k - q_e,k) >= d_min gives
    /// a_k >= (d_min - sep_k) / c_l for s = +1 and a_k <= (-d_min - sep_k) / c_l for s = -1.
    pub fn c4_bound(&self, l: usize, h: HalfSpace) -> (usize, T, bool) {
        let axis = h.axis.min(2);
        let s = self.sep[l][axis];
        if h.positive {
            (axis, (self.d_min - s) / self.cl[l], true)
        } else {
            (axis, (-self.d_min - s) / self.cl[l], false)
        }
    }

    /// The box C2 ∩ C3.
    pub fn base_box(&self) -> (Vector3<T>, Vector3<T>) {
        let [x, y, z] = &self.axes;
        (
            Vector3::new(x.lo, y.lo, z.lo),
            Vector3::new(x.hi, y.hi, z.hi),
        )
    }

    /// `(lo, hi)` intersected with half-space `h` of step `l`.
    fn restrict(
        &self,
        (mut lo, mut hi): (Vector3<T>, Vector3<T>),
        l: usize,
        h: HalfSpace,
    ) -> (Vector3<T>, Vector3<T>) {
        let (axis, at, lower) = self.c4_bound(l, h);
        if lower {
            lo[axis] = lo[axis].at_least(at);
        } else {
            hi[axis] = hi[axis].at_most(at);
        }
        (lo, hi)
    }

    /// The strict box C2 ∩ C3 ∩ C4 under `choice` (its first L entries).
    pub fn strict_box(&self, choice: &[HalfSpace]) -> (Vector3<T>, Vector3<T>) {
        let mut b = self.base_box();
        for (l, h) in choice.iter().enumerate().take(self.steps) {
            b = self.restrict(b, l, *h);
        }
        b
    }

    /// Projects a* onto `bx` ∩ C1 if that is non-empty: (a, ||a - a*||^2, evaluations). Out of
    /// line: one copy for its two call sites.
    #[inline(never)]
    fn project(&self, (lo, hi): &(Vector3<T>, Vector3<T>)) -> Option<(Vector3<T>, T, u32)> {
        let box_ok = (0..3).all(|i| lo[i] <= hi[i]);
        if !box_ok || (clip(&self.c, lo, hi) - self.c).norm_squared() > self.r2 {
            return None;
        }
        let (a, evals) = project_box_ball(&self.a_star, lo, hi, &self.c, self.r2);
        Some((a, (a - self.a_star).norm_squared(), evals))
    }

    /// The strict problem with C4's half-spaces chosen (module docs): for L = 1 the best of the
    /// six (exact: C4 is their union); for L > 1 the better of the coasting choice and one
    /// greedy pass over the steps, each step taking the best of its six half-spaces given the
    /// earlier steps' choices, the later steps unconstrained. At most 1 + 6 L projections (the
    /// coasting choice's is skipped for L = 1), each at most 7 evaluations. Returns the
    /// solution (None if no tried choice is feasible) and the evaluations spent.
    pub fn solve_strict(&self) -> (Option<Strict<T>>, u32) {
        let mut evals = 0;
        let mut coasting = [HalfSpace::default(); L_MAX];
        for (l, h) in coasting.iter_mut().enumerate().take(self.steps) {
            *h = self.coasting_choice(l);
        }
        let mut best: Option<(T, Strict<T>)> = None;
        if self.steps > 1 {
            if let Some((a, f, e)) = self.project(&self.strict_box(&coasting)) {
                evals += e;
                if f == T::zero() {
                    // a* itself is feasible: nothing beats it.
                    return (
                        Some(Strict {
                            a,
                            choice: coasting,
                        }),
                        evals,
                    );
                }
                best = Some((
                    f,
                    Strict {
                        a,
                        choice: coasting,
                    },
                ));
            }
        }
        // Greedy pass; the coasting half-space is tried first and kept on ties.
        let mut choice = coasting;
        let mut prefix = self.base_box();
        let mut greedy: Option<(T, Vector3<T>)> = None;
        for l in 0..self.steps {
            let first = coasting[l];
            let mut step: Option<(T, HalfSpace, Vector3<T>)> = None;
            for k in 0..6 {
                let h = if k == 0 {
                    first
                } else {
                    let other = HalfSpace::ALL[k - 1];
                    // The five others in a fixed order, skipping the coasting one.
                    if other == first {
                        HalfSpace::ALL[5]
                    } else {
                        other
                    }
                };
                let bx = self.restrict(prefix, l, h);
                // A lower bound: the distance to the box alone.
                if let Some((f, _, _)) = step {
                    let box_ok = (0..3).all(|i| bx.0[i] <= bx.1[i]);
                    if !box_ok
                        || (clip(&self.a_star, &bx.0, &bx.1) - self.a_star).norm_squared() >= f
                    {
                        continue;
                    }
                }
                if let Some((a, f, e)) = self.project(&bx) {
                    evals += e;
                    if step.is_none_or(|(fs, _, _)| f < fs) {
                        step = Some((f, h, a));
                    }
                }
            }
            let Some((f, h, a)) = step else {
                greedy = None;
                break;
            };
            choice[l] = h;
            prefix = self.restrict(prefix, l, h);
            greedy = Some((f, a));
        }
        if let Some((f, a)) = greedy {
            if best.as_ref().is_none_or(|(fb, _)| f < *fb) {
                best = Some((f, Strict { a, choice }));
            }
        }
        (best.map(|(_, s)| s), evals)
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
        ((r2 - k) / dd).root().at_least(t_a).at_most(t_b)
    } else {
        t_a
    };
    (point(tau), evals)
}
