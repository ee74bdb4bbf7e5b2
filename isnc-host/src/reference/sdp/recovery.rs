//! From the SDP's answer of one schedule to a verified allocation.
//!
//! The relaxed optimum of eq. ProblemFormulationRAIII is rank one where the SDR is tight (the
//! paper's claim), and the principal eigenvectors are then the answer ([`Source::Extracted`]).
//! Where a user's robust leakage is active it is not exactly rank one (measured ratio
//! 0.99-0.9997): the extracted beams lose SINR (the users' power in the other eigen-directions)
//! or C3 (the AN's power in the other directions jammed part of the uncertainty ball). Every
//! path below produces beams that the exact verifier ([`crate::reference::verify`]) then decides; the
//! schedule's answer is the verified candidate of least tracking MSE:
//!
//! 1. [`Source::Extracted`]: the principal eigenvectors, as they are;
//! 2. [`Source::PowerRepair`] / [`Source::LeakageRepair`]: the extracted directions with the
//!    powers re-solved: for an AN power p_e the user powers that meet every SINR at
//!    Gamma (1 + SDP_MARGIN) exactly are affine in p_e, p(p_e) = p0 + p_e p1 (eq. DownlinkRate
//!    as a linear system); the budget gives p_e <= p_e,max. The MSE falls with p_e (the sensing
//!    gain is p_e |a^H u_e|^2), C3 (eq. EavesdroppingUAVRate over the ball) is not monotone in
//!    it, so p_e is the largest point of a descending grid on [0, p_e,max] that passes, refined
//!    by bisection toward the grid point above. At p_e,max it is the SINR repair, below it the
//!    leakage repair;
//! 3. [`Source::Core`]: the core's design of the same schedule
//!    ([`isnc_core::allocation::allocate_schedule`]), a certificate in its own right;
//! 4. only if no SDP-derived candidate passes: [`Source::Randomised`], Gaussian randomisation
//!    w_k = U V_k Lambda_k^{1/2} z (z ~ CN(0, I), so E w w^H = W_k) of the relaxed covariances
//!    with the power repair of 2., and [`Source::PhaseOne`], the phase-one point (strictly
//!    feasible by its slack) extracted and repaired likewise;
//! 5. the caller's certificates ([`Source::Restricted`], [`Source::Given`]).

use super::formulation::{Schedule, Solved};
use super::{SdpOutcome, SdpSettings, SolverRun, SDP_MARGIN};
use crate::reference::verify::{self, Covariance, TOLERANCE};
use isnc_core::allocation::{self, sinr_target, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;
use nalgebra::{Complex, DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Which path produced a schedule's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Source {
    /// The principal eigenvectors of the main SDP's answer.
    Extracted,
    /// The extracted directions, SINR-exact powers, the AN filling the budget.
    PowerRepair,
    /// The extracted directions, SINR-exact powers, the AN power lowered until C3 holds.
    LeakageRepair,
    /// Gaussian randomisation of the relaxed covariances, powers repaired.
    Randomised,
    /// The phase-one point, extracted and repaired.
    PhaseOne,
    /// The core's design of the schedule.
    Core,
    /// A larger schedule's verified answer without the users beyond K~.
    Restricted,
    /// A certificate of the caller's (e.g. the on-board allocation).
    Given,
}

impl Source {
    /// Every source, in the order of the recovery.
    pub const ALL: [Source; 8] = [
        Source::Extracted,
        Source::PowerRepair,
        Source::LeakageRepair,
        Source::Randomised,
        Source::PhaseOne,
        Source::Core,
        Source::Restricted,
        Source::Given,
    ];

    /// A short name for reports.
    pub fn label(&self) -> &'static str {
        match self {
            Source::Extracted => "extracted",
            Source::PowerRepair => "power-repair",
            Source::LeakageRepair => "leakage-repair",
            Source::Randomised => "randomised",
            Source::PhaseOne => "phase-one",
            Source::Core => "core",
            Source::Restricted => "restricted",
            Source::Given => "given",
        }
    }

    /// Derived from an SDP solution (of this schedule's main SDP or phase one).
    pub fn from_sdp(&self) -> bool {
        !matches!(self, Source::Core | Source::Restricted | Source::Given)
    }
}

/// U X U^H.
pub(super) fn lift(u: &[Steering<f64>], x: &DMatrix<Complex<f64>>) -> Covariance {
    let mut w = Covariance::zeros();
    for (i, ui) in u.iter().enumerate() {
        for (j, uj) in u.iter().enumerate() {
            w += ui * uj.adjoint() * x[(i, j)];
        }
    }
    w
}

/// Principal component sqrt(lambda_max) U v_max and lambda_max / Tr(X^+).
fn principal(u: &[Steering<f64>], x: &DMatrix<Complex<f64>>) -> (Steering<f64>, f64) {
    let herm = (x + x.adjoint()) * Complex::new(0.5, 0.0);
    let eig = herm.symmetric_eigen();
    let (mut top, mut lmax) = (0, f64::NEG_INFINITY);
    let mut pos = 0.0;
    for (i, l) in eig.eigenvalues.iter().enumerate() {
        pos += l.max(0.0);
        if *l > lmax {
            lmax = *l;
            top = i;
        }
    }
    if lmax <= 0.0 || !lmax.is_finite() {
        return (Steering::zeros(), 1.0);
    }
    let v = eig.eigenvectors.column(top);
    let mut w = Steering::zeros();
    for (i, ui) in u.iter().enumerate() {
        w += ui * v[i];
    }
    (w * Complex::new(lmax.sqrt(), 0.0), lmax / pos)
}

/// A draw w = U V Lambda^{1/2} z, z ~ CN(0, I): E w w^H = U X U^H.
fn draw(u: &[Steering<f64>], x: &DMatrix<Complex<f64>>, rng: &mut ChaCha8Rng) -> Steering<f64> {
    let herm = (x + x.adjoint()) * Complex::new(0.5, 0.0);
    let eig = herm.symmetric_eigen();
    let r = u.len();
    let mut coef = vec![Complex::new(0.0, 0.0); r];
    for (j, l) in eig.eigenvalues.iter().enumerate() {
        let s = l.max(0.0).sqrt() * std::f64::consts::FRAC_1_SQRT_2;
        let re: f64 = StandardNormal.sample(rng);
        let im: f64 = StandardNormal.sample(rng);
        let z = Complex::new(re * s, im * s);
        for (i, c) in coef.iter_mut().enumerate() {
            *c += eig.eigenvectors[(i, j)] * z;
        }
    }
    let mut w = Steering::zeros();
    for (ui, c) in u.iter().zip(&coef) {
        w += ui * *c;
    }
    w
}

fn finite(x: &DMatrix<Complex<f64>>) -> bool {
    x.iter().all(|z| z.re.is_finite() && z.im.is_finite())
}

fn unit(w: &Steering<f64>) -> Option<Steering<f64>> {
    let n = w.norm();
    (n > 0.0 && n.is_finite()).then(|| w / Complex::new(n, 0.0))
}

/// The SDP point's rank-one beams: the precoders, the least rank-one ratio, and whether the
/// relaxed covariances themselves pass the verifier.
fn extract(
    problem: &SlotProblem<f64>,
    solved: &Solved,
    users: &[usize],
) -> (Precoders<f64>, f64, bool) {
    let mut pre = Precoders::jam_only(&Steering::zeros(), 0.0);
    let mut ratio: f64 = 1.0;
    let mut wk: [Covariance; K_MAX] = [Covariance::zeros(); K_MAX];
    for (i, &u) in users.iter().enumerate() {
        let (w, r) = principal(&solved.basis, &solved.w[i]);
        pre.served[u] = true;
        pre.w[u] = w;
        wk[u] = lift(&solved.basis, &solved.w[i]);
        ratio = ratio.min(r);
    }
    let (w_e, r) = principal(&solved.basis, &solved.w_e);
    pre.w_e = w_e;
    ratio = ratio.min(r);
    let relaxed = verify::covariances_hold(
        problem,
        &pre.served,
        &wk,
        &lift(&solved.basis, &solved.w_e),
        TOLERANCE,
    );
    (pre, ratio, relaxed)
}

/// The SINR-exact user powers of fixed unit directions: p(p_e) = p0 + p_e p1 meets every SINR
/// at Gamma (1 + SDP_MARGIN) exactly ((diag(|h_k^H u_k|^2) - Gamma' F) p =
/// Gamma' (p_e |h_k^H u_e|^2 + sigma^2)); p_e,max fills the budget p_max (1 - SDP_MARGIN).
struct Powers {
    p0: DVector<f64>,
    p1: DVector<f64>,
    p_e_max: f64,
}

fn sinr_powers(
    problem: &SlotProblem<f64>,
    users: &[usize],
    dirs: &[Steering<f64>],
    an: &Steering<f64>,
) -> Option<Powers> {
    let p = &problem.params;
    let g = sinr_target(p) * (1.0 + SDP_MARGIN);
    let budget = p.p_max * (1.0 - SDP_MARGIN);
    let k = users.len();
    let mut m = DMatrix::<f64>::zeros(k, k);
    let mut r0 = DVector::<f64>::zeros(k);
    let mut r1 = DVector::<f64>::zeros(k);
    for (i, &ui) in users.iter().enumerate() {
        let h = &problem.h[ui];
        for (j, dj) in dirs.iter().enumerate() {
            let c = h.dotc(dj).norm_sqr();
            m[(i, j)] = if i == j { c } else { -g * c };
        }
        r0[i] = g * p.noise_user;
        r1[i] = g * h.dotc(an).norm_sqr();
    }
    let (p0, p1) = if k == 0 {
        (r0, r1)
    } else {
        let lu = m.lu();
        (lu.solve(&r0)?, lu.solve(&r1)?)
    };
    if p0
        .iter()
        .chain(p1.iter())
        .any(|x| !x.is_finite() || *x < 0.0)
    {
        return None;
    }
    let p_e_max = (budget - p0.sum()) / (1.0 + p1.sum());
    (p_e_max.is_finite() && p_e_max >= 0.0).then_some(Powers { p0, p1, p_e_max })
}

fn with_powers(
    users: &[usize],
    dirs: &[Steering<f64>],
    an: &Steering<f64>,
    pw: &Powers,
    p_e: f64,
) -> Precoders<f64> {
    let mut out = Precoders::jam_only(an, p_e);
    for (j, &u) in users.iter().enumerate() {
        out.served[u] = true;
        out.w[u] = dirs[j] * Complex::new((pw.p0[j] + p_e * pw.p1[j]).sqrt(), 0.0);
    }
    out.w_e = an * Complex::new(p_e.sqrt(), 0.0);
    out
}

/// Fractions of p_e,max tried, descending.
const AN_GRID: [f64; 9] = [1.0, 0.999, 0.99, 0.97, 0.9, 0.75, 0.5, 0.25, 0.0];

/// Bisection steps between the first passing grid point and the one above it.
const AN_BISECTIONS: usize = 10;

/// The repaired allocation of fixed directions with the largest AN power that passes the
/// verifier, and whether that is p_e,max (the budget; else C3 made it lower).
fn repair(
    problem: &SlotProblem<f64>,
    users: &[usize],
    dirs: &[Steering<f64>],
    an: &Steering<f64>,
) -> Option<(Precoders<f64>, bool)> {
    let pw = sinr_powers(problem, users, dirs, an)?;
    let ok = |f: f64| {
        let pre = with_powers(users, dirs, an, &pw, f * pw.p_e_max);
        verify::holds(problem, &pre, TOLERANCE).then_some(pre)
    };
    let mut above = None;
    for f in AN_GRID {
        if let Some(pre) = ok(f) {
            let Some(mut hi) = above else {
                return Some((pre, true));
            };
            let (mut lo, mut best) = (f, pre);
            for _ in 0..AN_BISECTIONS {
                let mid = 0.5 * (lo + hi);
                match ok(mid) {
                    Some(p) => {
                        lo = mid;
                        best = p;
                    }
                    None => hi = mid,
                }
            }
            return Some((best, false));
        }
        above = Some(f);
    }
    None
}

/// The unit directions of precoders' served users (in `users` order) and of the AN (the
/// direction of e = h^_be when the AN is zero).
fn directions(
    problem: &SlotProblem<f64>,
    pre: &Precoders<f64>,
    users: &[usize],
) -> Option<(Vec<Steering<f64>>, Steering<f64>)> {
    let dirs = users
        .iter()
        .map(|&u| unit(&pre.w[u]))
        .collect::<Option<Vec<_>>>()?;
    let an = unit(&pre.w_e).or_else(|| unit(&problem.a_e))?;
    Some((dirs, an))
}

/// The candidates of an SDP point: as extracted (labelled `as_is`) and repaired (labelled
/// `repaired_as`, or by the repair: at the budget or below it).
fn from_point(
    problem: &SlotProblem<f64>,
    users: &[usize],
    pre: &Precoders<f64>,
    as_is: Source,
    repaired_as: Option<Source>,
    out: &mut Candidates,
) {
    out.offer(problem, as_is, *pre);
    let fixed = directions(problem, pre, users).and_then(|(d, an)| repair(problem, users, &d, &an));
    match fixed {
        Some((fixed, at_max)) => {
            let s = repaired_as.unwrap_or(if at_max {
                Source::PowerRepair
            } else {
                Source::LeakageRepair
            });
            out.push(problem, s, fixed, true);
        }
        None => out
            .tried
            .push((repaired_as.unwrap_or(Source::LeakageRepair), false)),
    }
}

/// Verified candidates of a schedule and the log of every path tried.
#[derive(Default)]
struct Candidates {
    /// (source, beams, predicted MSE) of each candidate that passed.
    ok: Vec<(Source, Precoders<f64>, f64)>,
    tried: Vec<(Source, bool)>,
}

impl Candidates {
    /// Adds `pre` if it passes the verifier.
    fn offer(&mut self, problem: &SlotProblem<f64>, source: Source, pre: Precoders<f64>) {
        let ok = verify::holds(problem, &pre, TOLERANCE);
        self.push(problem, source, pre, ok);
    }

    /// Logs `pre` and keeps it if `ok` (it passed the verifier).
    fn push(&mut self, problem: &SlotProblem<f64>, source: Source, pre: Precoders<f64>, ok: bool) {
        self.tried.push((source, ok));
        if ok {
            self.keep(problem, source, pre);
        }
    }

    /// Keeps `pre` (it passed the verifier) without logging it.
    fn keep(&mut self, problem: &SlotProblem<f64>, source: Source, pre: Precoders<f64>) {
        let gain = problem.a_e.dotc(&pre.w_e).norm_sqr();
        let mse = problem.info.mse(gain).unwrap_or(f64::INFINITY);
        self.ok.push((source, pre, mse));
    }

    /// Some candidate derived from an SDP solution passed.
    fn any_from_sdp(&self) -> bool {
        self.ok.iter().any(|(s, _, _)| s.from_sdp())
    }

    /// The candidate of least MSE (the first of equals).
    fn best(&self) -> Option<&(Source, Precoders<f64>, f64)> {
        self.ok.iter().fold(
            None,
            |acc: Option<&(Source, Precoders<f64>, f64)>, c| match acc {
                Some(a) if a.2 <= c.2 => Some(a),
                _ => Some(c),
            },
        )
    }
}

/// What [`solve_schedule`] found for one schedule.
#[derive(Debug, Clone)]
pub struct ScheduleSolve {
    /// The main SDP's run.
    pub sdp: SolverRun,
    /// Every path tried, in order, and whether its allocation passed the verifier.
    pub tried: Vec<(Source, bool)>,
    /// The verified allocation of least MSE, if any path produced one.
    pub answer: Option<SdpOutcome>,
}

/// The users of schedule K~ = `k_tilde` (the first K~ in correlation order).
pub(super) fn schedule_users(problem: &SlotProblem<f64>, k_tilde: usize) -> Vec<usize> {
    problem
        .correlation_order()
        .iter()
        .take(k_tilde.min(problem.params.users.min(K_MAX)))
        .copied()
        .collect()
}

/// Whether `pre` serves exactly `users`.
pub(super) fn serves(pre: &Precoders<f64>, users: &[usize]) -> bool {
    (0..K_MAX).all(|k| pre.served[k] == users.contains(&k))
}

/// Solves the main SDP of schedule K~ = `k_tilde` and recovers its verified allocation (the
/// paths of the module doc, without caller certificates or a phase-one point).
pub fn solve_schedule(
    problem: &SlotProblem<f64>,
    k_tilde: usize,
    settings: &SdpSettings,
) -> crate::Result<ScheduleSolve> {
    solve_schedule_with(problem, k_tilde, settings, None, &[])
}

/// [`solve_schedule`] with the phase-one point of the schedule (if it was solved) and the
/// caller's certificates (each is used only if it serves exactly the schedule's users).
pub(super) fn solve_schedule_with(
    problem: &SlotProblem<f64>,
    k_tilde: usize,
    settings: &SdpSettings,
    phase_one: Option<&Solved>,
    certificates: &[(Source, Precoders<f64>)],
) -> crate::Result<ScheduleSolve> {
    let users = schedule_users(problem, k_tilde);
    let solved = Schedule::new(problem, &users, settings.formulation).solve(settings, false)?;
    let usable_point = solved.w.iter().all(finite) && finite(&solved.w_e);
    let (pre, ratio, relaxed_ok) = if usable_point {
        extract(problem, &solved, &users)
    } else {
        (Precoders::jam_only(&Steering::zeros(), 0.0), 0.0, false)
    };
    let sdp = solved.run(ratio, relaxed_ok);
    let mut c = Candidates::default();
    if usable_point {
        from_point(problem, &users, &pre, Source::Extracted, None, &mut c);
    }
    if let Some(core) = allocation::allocate_schedule(problem, k_tilde)? {
        if serves(&core.precoders, &users) {
            c.offer(problem, Source::Core, core.precoders);
        }
    }
    for (s, cert) in certificates {
        if serves(cert, &users) {
            c.offer(problem, *s, *cert);
        }
    }
    if !c.any_from_sdp() {
        if usable_point {
            randomise(problem, &users, &solved, settings.randomisations, &mut c);
        }
        if let Some(p1) = phase_one.filter(|p| p.w.iter().all(finite) && finite(&p.w_e)) {
            let (pre, _, _) = extract(problem, p1, &users);
            let one = Some(Source::PhaseOne);
            from_point(problem, &users, &pre, Source::PhaseOne, one, &mut c);
        }
    }
    let answer = c.best().map(|(source, pre, _)| {
        let verification = verify::verify(problem, pre, TOLERANCE);
        SdpOutcome {
            source: *source,
            precoders: *pre,
            xi: verification.mse,
            objective: allocation::objective(
                &problem.params,
                problem.omega,
                k_tilde,
                verification.mse,
            ),
            verification,
        }
    });
    Ok(ScheduleSolve {
        sdp,
        tried: c.tried,
        answer,
    })
}

/// Gaussian randomisation of the relaxed covariances: `draws` draws (the AN kept principal in
/// the even ones, drawn too in the odd ones), each repaired; deterministic (seeded by K~).
fn randomise(
    problem: &SlotProblem<f64>,
    users: &[usize],
    solved: &Solved,
    draws: usize,
    out: &mut Candidates,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5d9 + users.len() as u64);
    let (an_principal, _) = principal(&solved.basis, &solved.w_e);
    let mut passed = 0usize;
    for i in 0..draws {
        let dirs: Option<Vec<Steering<f64>>> = solved
            .w
            .iter()
            .map(|x| unit(&draw(&solved.basis, x, &mut rng)))
            .collect();
        let an = if i % 2 == 0 {
            unit(&an_principal)
        } else {
            unit(&draw(&solved.basis, &solved.w_e, &mut rng))
        };
        let (Some(dirs), Some(an)) = (dirs, an.or_else(|| unit(&problem.a_e))) else {
            continue;
        };
        if let Some((pre, _)) = repair(problem, users, &dirs, &an) {
            out.keep(problem, Source::Randomised, pre);
            passed += 1;
        }
    }
    out.tried.push((Source::Randomised, passed > 0));
}
