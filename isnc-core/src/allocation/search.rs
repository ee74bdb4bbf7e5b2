//! The schedule search: K_p by the power test, bisection over the robust schedules, the argmax of
//! Obj(K~), and the chosen schedule's beams built and verified as vectors.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The triangular factorisations read most clearly with row and column indices.
#![allow(clippy::needless_range_loop)]

use super::*;

impl<T: Real> Allocation<T> {
    /// Nobody served, no power: a slot for [`allocate_into`].
    pub fn empty() -> Self {
        Self {
            precoders: Precoders::jam_only(&Steering::zeros(), T::zero()),
            served: 0,
            objective: T::zero(),
            mse: T::zero(),
            sensing_gain: T::zero(),
            order: core::array::from_fn(|i| i),
        }
    }

    /// Completes an allocation of `k` users whose precoders are set: sensing gain, tracking MSE
    /// and objective.
    pub(super) fn complete(
        &mut self,
        problem: &SlotProblem<T>,
        pre: &Prepared<T>,
        k: usize,
    ) -> Result<(), Error> {
        let g = dotc(&problem.a_e, &self.precoders.w_e).norm_sqr();
        self.served = k;
        self.sensing_gain = finite(g, "sensing gain")?;
        // A finite but huge prior (e.g. an entry of f64::MAX) passes the input checks and
        // overflows here: a typed error, not an Ok with an infinite MSE.
        self.mse = finite(pre.mse.mse(g)?, "tracking MSE")?;
        self.objective = finite(
            objective(&problem.params, problem.omega, k, self.mse),
            "objective",
        )?;
        Ok(())
    }
}

/// The beams of a robust schedule as vectors into `out`, if they pass the acceptance test on
/// the vectors ([`accept`], C3 over the ball with `C3_OVER_BALL`): the Gram-domain design is
/// exact in exact arithmetic, the test catches rounding. `Ok(false)` if they fail.
#[inline(never)]
pub(super) fn materialize<T: Real, const C3_OVER_BALL: bool>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    s: &Schedule<T>,
    p_e: T,
    out: &mut Allocation<T>,
) -> Result<bool, Error> {
    if !s.beams(pre, &problem.h, &problem.a_e, p_e, &mut out.precoders)
        || !accept::<T, C3_OVER_BALL>(pre, &problem.h, s.k, &out.precoders)
    {
        return Ok(false);
    }
    out.complete(problem, pre, s.k)?;
    Ok(true)
}

/// All power as AN toward the predicted E-UAV, nobody served (K~ = 0, always valid).
pub(super) fn jam_only<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    jam_only_into(&mut out.precoders, &problem.a_e, pre.power);
    out.complete(problem, pre, 0)
}

/// The design for the schedule of the first `k` users in correlation order into `out`, or
/// `Ok(false)` if it finds no allocation that passes its own (conservative) checks
/// ([`robust_schedule`], then [`materialize`]).
pub(super) fn design<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k: usize,
    out: &mut Allocation<T>,
) -> Result<bool, Error> {
    if k > problem.params.users.min(K_MAX) {
        return Ok(false);
    }
    if k == 0 {
        jam_only(problem, pre, out)?;
        return Ok(true);
    }
    let mut s = Schedule::zeroed();
    match robust_schedule(pre, &problem.h, k, &mut s) {
        Some(p_e) => materialize::<T, true>(problem, pre, &s, p_e, out),
        None => Ok(false),
    }
}

/// The design for the schedule of the first `k_tilde` users in correlation order (k_tilde = 0:
/// all power as AN toward the predicted E-UAV), or `None` if the design finds no allocation that
/// passes its checks. The building block of [`allocate`]; the host's reference uses it as a
/// feasibility certificate.
pub fn allocate_schedule<T: Real>(
    problem: &SlotProblem<T>,
    k_tilde: usize,
) -> Result<Option<Allocation<T>>, Error> {
    let mut pre = Prepared::zeroed();
    prepare(problem, &mut pre)?;
    let mut out = Allocation::empty();
    out.order = pre.order;
    Ok(design(problem, &pre, k_tilde, &mut out)?.then_some(out))
}

/// The on-board allocation of one slot: the argmax of Obj(K~) over the candidate schedules
/// K~ = 0, 1, ..., K of the correlation-sorted users, each with the robust design of this module.
///
/// The largest schedule whose zero-forcing powers fit the budget, K_p, is found in the Gram
/// domain (cheap). With omega = 0 the objective is K~ / K, so the answer is the largest valid
/// schedule, found by bisection over 0..=K_p (the exact problem's feasibility is monotone in
/// K~: dropping a user keeps an allocation feasible; this design's is nearly so). At most
/// ceil(log2(K_p + 1)) designs; measured, trying K_p first (usually infeasible) cost 25 % more
/// at the median slot. With omega > 0 every schedule
/// up to K_p is designed and compared. K~ = 0 (all power as AN) is always valid, so an
/// allocation always exists for valid inputs.
pub fn allocate<T: Real>(problem: &SlotProblem<T>) -> Result<Allocation<T>, Error> {
    let mut out = Allocation::empty();
    allocate_into(problem, &mut out)?;
    Ok(out)
}

/// [`allocate`] into `out` (overwritten), for callers that keep the ~1.5 KiB allocation off
/// the return path (the firmware's stack).
pub fn allocate_into<T: Real>(
    problem: &SlotProblem<T>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    allocate_near(problem, None, out)
}

/// [`allocate_into`] with the schedule search (omega = 0) started next to K~ = `hint`, e.g. the
/// previous slot's (the flight pipeline's): the schedule of hint + 1 users is designed first
/// (the hint's own where hint + 1 exceeds K_p), then its neighbour on the side where the answer
/// lies (after a refusal of hint + 1 and of the hint, also hint - 1), then the bisection goes on
/// in what is left. When K~ holds or rises by one that is 2 designs (1 when the rise reaches
/// K_p), when it falls by one 3, instead of ceil(log2(K_p + 1)); at most 3 + ceil(log2(K_p +
/// 1)). Measured over 10
/// recordings, starting one above the hint rather than at it: the same answers, the largest
/// slot 178 874 -> 168 965 instructions (a rise to K_p no longer designs the schedule it
/// leaves); a third guess: a fall by one no longer bisects from 0 (6 designs -> 3). On monotone
/// feasibility the answer is the bisection's; the hint only decides the order of the designs.
/// A problem with an uncertainty set ([`SlotProblem::set`]) is allocated over it,
/// [`allocate_over_set`] (its search guided by the hint as this one).
pub fn allocate_near<T: Real>(
    problem: &SlotProblem<T>,
    hint: Option<usize>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    match &problem.set {
        Some(set) => allocate_over_set(problem, set, hint, out),
        None => allocate_over_ball(problem, hint, out),
    }
}

/// [`allocate_near`] over the paper's ball. Out of line, as [`allocate_over_set`] is: each keeps
/// its prepared problem in its own frame, so the other's is not on the stack.
#[inline(never)]
fn allocate_over_ball<T: Real>(
    problem: &SlotProblem<T>,
    hint: Option<usize>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    let mut pre = Prepared::zeroed();
    prepare(problem, &mut pre)?;
    let k_p = pre.power_feasible(problem.params.users.min(K_MAX));
    out.order = pre.order;
    if problem.omega > T::zero() {
        best_objective(problem, &pre, k_p, out)
    } else {
        largest_valid(problem, &pre, k_p, hint, out)
    }
}

/// omega > 0: the argmax of Obj(K~) over every schedule up to `k_p`.
#[inline(never)]
pub(super) fn best_objective<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k_p: usize,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    jam_only(problem, pre, out)?;
    let mut candidate = *out;
    for k in 1..=k_p {
        if design(problem, pre, k, &mut candidate)? && candidate.objective >= out.objective {
            *out = candidate;
        }
    }
    Ok(())
}

/// omega = 0: the largest valid schedule up to `k_p`. The search runs in the Gram domain; only
/// the winner's beams are built and tested as vectors (if rounding fails them, the next smaller
/// schedule is tried).
#[inline(never)]
pub(super) fn largest_valid<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k_p: usize,
    hint: Option<usize>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    let mut hi = k_p + 1;
    let mut hint = hint;
    // Bound: hi falls strictly every pass (hi = k < hi), so at most K_p passes, each one
    // search of at most 3 + ceil(log2 hi) designs and one materialization; in practice one
    // pass (a materialization failing by rounding is rare). The hint guides the first.
    // Two schedule buffers: the candidate and the best so far (no copies of either).
    let mut bufs = [Schedule::zeroed(), Schedule::zeroed()];
    while let Some((k, p_e, b)) = largest_robust(pre, &problem.h, hi, hint.take(), &mut bufs) {
        if materialize::<T, true>(problem, pre, &bufs[b], p_e, out)? {
            return Ok(());
        }
        hi = k;
    }
    jam_only(problem, pre, out)
}

/// The largest K~ in 1..hi with a robust schedule, by bisection (see [`allocate`]), the first
/// (at most three) designs guided by `hint` (see [`allocate_near`]): (K~, its AN power, the buffer of
/// `bufs` that holds it).
pub(super) fn largest_robust<T: Real>(
    pre: &Prepared<T>,
    h: &[Steering<T>; K_MAX],
    hi: usize,
    hint: Option<usize>,
    bufs: &mut [Schedule<T>; 2],
) -> Option<(usize, T, usize)> {
    // The successes of a bisection rise, so the last is the best; each design goes into the
    // buffer that does not hold it.
    let mut best: Option<(usize, T, usize)> = None;
    largest_guided(hi, hint, |k| {
        let b = best.map_or(0, |(_, _, b)| 1 - b);
        let p_e = robust_schedule(pre, h, k, &mut bufs[b]);
        if let Some(p_e) = p_e {
            best = Some((k, p_e, b));
        }
        p_e.is_some()
    });
    best
}

/// The largest K~ in 1..hi for which `holds(K~)`, by bisection (feasibility nearly monotone in
/// K~), the first (at most three) trials guided by `hint` (see [`allocate_near`]); `None` if
/// none holds. The ball's search and the set's ([`super::allocate_over_set`]).
pub(super) fn largest_guided(
    hi: usize,
    hint: Option<usize>,
    mut holds: impl FnMut(usize) -> bool,
) -> Option<usize> {
    // Largest K~ that holds in [lo, hi): lo = 0 stands for "none found".
    let (mut lo, mut hi) = (0, hi);
    // One above the hint's schedule, then its neighbour toward the answer, and after a first
    // refusal one more step down (a fall by one then costs 3 designs, not a bisection from 0).
    let (mut guess, mut guesses) = (hint.map(|k| (k + 1).min(hi.saturating_sub(1))), 2);
    let mut fell = false;
    // Bound: every trial shrinks [lo, hi) (at most 3 guesses), the others halve it: at most
    // 3 + ceil(log2 hi) trials.
    while hi - lo > 1 {
        let guessed = guess.take().filter(|&k| guesses > 0 && lo < k && k < hi);
        let mid = guessed.unwrap_or((lo + hi) / 2);
        guesses -= usize::from(guessed.is_some());
        if holds(mid) {
            lo = mid;
            guess = guessed.map(|k| k + 1);
        } else {
            hi = mid;
            guess = guessed.map(|k| k - 1);
            if guessed.is_some() && !fell {
                fell = true;
                guesses += 1;
            }
        }
    }
    (lo > 0).then_some(lo)
}
