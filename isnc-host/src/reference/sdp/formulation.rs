//! The SDP of one schedule (eq. ProblemFormulationRAIII) and its phase one, in the reduced
//! exact basis and scaled units (see the module doc of [`super`]).
//!
//! Variables, in order: the users' X_k (r x r Hermitian each), the AN's X_e, the S-procedure
//! multipliers eps_k of eq. C3LMI, then either the six t_i of C4a/C4b and xi (main problem) or
//! the common slack s (phase one), then (with [`LeakageForm::Schur`]) the tau_k of the users'
//! reduced LMIs, or (over a covariance-shaped set, [`SlotProblem::set`]) the multipliers t_k of
//! the set's ellipsoid (eps_k is then the residual ball's).
//!
//! **C3 over the set** S = { M z + r : z in R^3, |z| <= 1, |r| <= rho } (docs/design.md §4,
//! `crate::reference::ellipsoid`). The basis then also spans M's columns, so the reduction stays
//! exact (projecting W onto the span keeps h^ + M z and shortens r: the projected set lies in S).
//! In the scaled units of [`super::LeakageForm`], u = U^H h / |h^_be| = e_0 + N z + r' with
//! N = U^H M / |h^_be|, |r'| <= rho' = rho / |h^_be|, and C3 is u^H Y u <= kappa on that set. z is
//! real, so the S-procedure lives in the real variables y = (1, z, Re r', Im r') (4 + 2r of them):
//! u^H Y u = y^T T^T Y~ T y with T = [e_0~, N~, I_2r] and Y~ = [[Re Y, -Im Y], [Im Y, Re Y]], so
//! the sufficient condition with multipliers t, eps >= 0 of |z|^2 <= 1 and |r'|^2 <= rho'^2 is
//!
//! ```text
//! diag(kappa - t - eps rho'^2, t I_3, eps I_2r) - T^T Y~ T >= 0,
//! ```
//!
//! the two-multiplier S-procedure whose minimum over (t, eps) is the reference's bound
//! min_mu psi(mu) (the trust-region problem in z being exact, its dual is t; tested against it).
//! Its entries are Re(a^H Y b) over T's columns a, b read as complex vectors (e_0, the columns of
//! N, e_p and j e_p). With rho = 0 the residual's block is left out (y = (1, z); exact).

use super::interior;
use super::model::{Builder, HermVar, Lin, LinC};
use super::{
    usable, Formulation, LeakageForm, MseForm, SdpSettings, SdpSolver, SolverRun, SDP_MARGIN,
};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};
use isnc_core::allocation::{leakage_target, sinr_target, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::params::{M_E, M_TX};
use nalgebra::{Complex, DMatrix, Matrix6};
use std::time::Instant;

/// Orthonormal basis of span{e, vecs} starting with e (Gram-Schmidt, twice); `full` completes
/// it to a unitary basis of C^16 (the formulation as written).
fn basis(e: &Steering<f64>, vecs: &[Steering<f64>], full: bool) -> Vec<Steering<f64>> {
    let mut q: Vec<Steering<f64>> = vec![*e / Complex::new(e.norm(), 0.0)];
    let push = |v: &Steering<f64>, q: &mut Vec<Steering<f64>>| {
        let mut r = *v;
        for _ in 0..2 {
            for b in q.iter() {
                r -= b * b.dotc(&r);
            }
        }
        let n = r.norm();
        if n > 1e-9 * v.norm() && q.len() < M_TX {
            q.push(r / Complex::new(n, 0.0));
        }
    };
    for v in vecs {
        push(v, &mut q);
    }
    if full {
        for i in 0..M_TX {
            let mut v = Steering::zeros();
            v[i] = Complex::new(1.0, 0.0);
            push(&v, &mut q);
        }
    }
    q
}

/// The coordinates U^H v.
fn coords(u: &[Steering<f64>], v: &Steering<f64>) -> Vec<Complex<f64>> {
    u.iter().map(|b| b.dotc(v)).collect()
}

/// What a solve of one schedule's SDP returns (before extraction): the solver's last point,
/// whatever its status (the verifier decides whether it is of use).
pub(super) struct Solved {
    /// The status of the last run (Clarabel's vocabulary).
    pub(super) status: SolverStatus,
    /// The solver of the last run (the point's).
    pub(super) solver: SdpSolver,
    /// Interior-point iterations (over every attempt).
    pub(super) iterations: u32,
    /// Wall time of setup and solve (s, over every attempt).
    pub(super) seconds: f64,
    /// Runs: 1, or more where the first ended without a usable status (see
    /// [`Schedule::solve`]).
    pub(super) attempts: u32,
    /// xi (main problem, W units of Tr C_e) or the slack s (phase one).
    pub(super) objective: f64,
    /// The users' X_k in W (r x r, basis coordinates).
    pub(super) w: Vec<DMatrix<Complex<f64>>>,
    /// The AN's X_e in W.
    pub(super) w_e: DMatrix<Complex<f64>>,
    /// The basis U (r columns).
    pub(super) basis: Vec<Steering<f64>>,
    /// How far the point lies outside the cones ([`SolverRun::infeasibility`]).
    pub(super) infeasibility: f64,
}

impl Solved {
    /// The run's record, with what extraction found of its point (NaN and false where none
    /// was tried).
    pub(super) fn run(&self, rank_one_ratio: f64, relaxed_ok: bool) -> SolverRun {
        SolverRun {
            status: self.status,
            solver: self.solver,
            iterations: self.iterations,
            seconds: self.seconds,
            attempts: self.attempts,
            objective: self.objective,
            rank_one_ratio,
            relaxed_ok,
            infeasibility: self.infeasibility,
        }
    }
}

/// The schedule problem data shared by the main and phase-one SDPs.
pub(super) struct Schedule<'a> {
    problem: &'a SlotProblem<f64>,
    users: Vec<usize>,
    u: Vec<Steering<f64>>,
    g: Vec<Vec<Complex<f64>>>,
    scale: Vec<f64>,
    r: usize,
    /// Over the problem's set: N's columns U^H M_j / |h^_be| and rho' = rho / |h^_be|.
    set: Option<([Vec<Complex<f64>>; 3], f64)>,
}

impl<'a> Schedule<'a> {
    pub(super) fn new(
        problem: &'a SlotProblem<f64>,
        users: &[usize],
        formulation: Formulation,
    ) -> Self {
        let hs: Vec<Steering<f64>> = users.iter().map(|&k| problem.h[k]).collect();
        let columns: Vec<Steering<f64>> = problem
            .set
            .iter()
            .flat_map(|s| (0..3).map(|j| s.m.column(j).into_owned()))
            .collect();
        let spanned: Vec<Steering<f64>> = hs.iter().chain(&columns).copied().collect();
        let u = basis(&problem.h_be, &spanned, formulation == Formulation::Full);
        let g = hs.iter().map(|h| coords(&u, h)).collect();
        let hn = problem.h_be.norm();
        let set = problem.set.map(|s| {
            let n = std::array::from_fn(|j| {
                let c = s.m.column(j).into_owned() / Complex::new(hn, 0.0);
                coords(&u, &c)
            });
            (n, s.rho / hn)
        });
        let big_gamma = sinr_target(&problem.params);
        let scale = hs
            .iter()
            .map(|h| big_gamma * problem.params.noise_user / h.norm_squared())
            .collect();
        let r = u.len();
        Self {
            problem,
            users: users.to_vec(),
            u,
            g,
            scale,
            r,
            set,
        }
    }

    /// Builds and solves the SDP ([`Self::solve_once`]): with [`SdpSolver::NormalEquations`]
    /// first by the normal-equation interior point ([`interior`]); a run that ends without a
    /// usable status is run by Clarabel, and a Clarabel run that does once more with its static
    /// regularisation raised to [`SdpSettings::retry_regularisation`]; the last run's point is
    /// the answer (its status says whether it is of use). Measured (`isnc check allocation
    /// --slots 60 --seed 11`, Clarabel alone): 3 phase ones ended in `NumericalError` at a gap of
    /// 5.7e-5, just above Clarabel's reduced tolerance 5e-5, leaving their schedules undecided;
    /// with 1e-7 all three solved (`AlmostSolved`, slacks 0.439, 0.446, 0.432: infeasible). A
    /// step fraction of 0.95 solved two of them, qdldl all three at 3-5x the time, equilibration
    /// off none.
    pub(super) fn solve(&self, settings: &SdpSettings, phase_one: bool) -> crate::Result<Solved> {
        let mut attempts = Vec::with_capacity(3);
        if settings.solver == SdpSolver::NormalEquations {
            attempts.push(Attempt::Interior);
        }
        attempts.push(Attempt::Clarabel(settings.static_regularisation));
        if settings.retry_regularisation > settings.static_regularisation {
            attempts.push(Attempt::Clarabel(settings.retry_regularisation));
        }
        let mut done: Option<Solved> = None;
        for attempt in attempts {
            let mut run = self.solve_once(settings, attempt, phase_one)?;
            if let Some(before) = done.take() {
                run.iterations += before.iterations;
                run.seconds += before.seconds;
                run.attempts += before.attempts;
            }
            let stop = usable(run.status);
            done = Some(run);
            if stop {
                break;
            }
        }
        Ok(done.expect("at least one attempt"))
    }

    /// One run of the SDP by `attempt`'s solver. `phase_one`: minimise the common slack s of
    /// C1, C2 and the LMIs instead of xi (no C4).
    fn solve_once(
        &self,
        settings: &SdpSettings,
        attempt: Attempt,
        phase_one: bool,
    ) -> crate::Result<Solved> {
        let start = Instant::now();
        let p = &self.problem.params;
        let k = self.users.len();
        let r = self.r;
        let big_gamma = sinr_target(p) * (1.0 + SDP_MARGIN);
        let gamma = leakage_target(p) * (1.0 - SDP_MARGIN);
        let p_max = p.p_max * (1.0 - SDP_MARGIN);
        let sigma_u = p.noise_user;
        let hn2 = self.problem.h_be.norm_squared();
        let s_rel = self.problem.sigma_h2 / hn2;

        let nh = HermVar::len(r);
        let xs: Vec<HermVar> = (0..k).map(|i| HermVar { base: i * nh, r }).collect();
        let xe = HermVar { base: k * nh, r };
        // sigma_h^2 = 0 (GS: the wiretap channel known): C3bar's ball is a point and the
        // S-procedure LMI holds only in the limit eps -> infinity (no optimum is attained; both
        // solvers failed on such phase ones), where it is C3 at the nominal channel: the scalar
        // row kappa - Y_00 >= 0 (e is the first basis vector), exactly C3 with no error.
        let robust = s_rel > 0.0 || self.set.is_some();
        let n_eps = if robust { k } else { 0 };
        let eps0 = (k + 1) * nh;
        let tail = eps0 + n_eps;
        let (n0, slack) = if phase_one {
            (tail + 1, Some(tail))
        } else {
            (tail + 7, None)
        };
        // Over the set, the tau slots hold the ellipsoid's multipliers t_k (no Schur form).
        let schur = settings.leakage_form == LeakageForm::Schur && self.set.is_none();
        let tau0 = n0;
        let n = if schur || self.set.is_some() {
            n0 + n_eps
        } else {
            n0
        };
        let with_slack = |l: Lin, coef: f64| match slack {
            Some(s) => l.add(&Lin::var(s, coef), 1.0),
            None => l,
        };

        let mut bld = Builder::default();
        // Scalar constraints: C1, C2 (k), eps >= 0 (k) or (not robust) C3 (k), C4a; phase one:
        // s >= -1.
        let mut scalars = Vec::new();
        let mut c1 = Lin::constant(1.0).add(&xe.trace(), -p.p_max / p_max);
        for (x, c) in xs.iter().zip(&self.scale) {
            c1 = c1.add(&x.trace(), -c / p_max);
        }
        scalars.push(with_slack(c1, 1.0));
        for (i, gi) in self.g.iter().enumerate() {
            let hk2: f64 = gi.iter().map(|z| z.norm_sqr()).sum();
            let unit: Vec<Complex<f64>> = gi.iter().map(|z| z / hk2.sqrt()).collect();
            // C2 / (Gamma' sigma^2): (c_i |h_i|^2 / (Gamma' sigma^2)) u^H X_i u - sum_j ... - 1
            let mut l = xs[i]
                .quad(&unit)
                .scale(self.scale[i] * hk2 / (big_gamma * sigma_u));
            for (j, xj) in xs.iter().enumerate() {
                if j != i {
                    l = l.add(&xj.quad(&unit), -self.scale[j] * hk2 / sigma_u);
                }
            }
            l = l.add(&xe.quad(&unit), -p.p_max * hk2 / sigma_u);
            l = l.add(&Lin::constant(-1.0), 1.0);
            scalars.push(with_slack(l, 1.0));
        }
        // User i's leakage constants (beta, kappa) of C3bar and Y_i = X_i - beta X_e.
        let leak = |i: usize| {
            let ci = self.scale[i];
            (
                gamma * p.p_max / ci,
                gamma * p.noise_eve / (M_E as f64 * hn2 * ci),
            )
        };
        let y_of = |i: usize, a: usize, b: usize| {
            xs[i]
                .entry(a, b)
                .add(&xe.entry(a, b), Complex::new(-leak(i).0, 0.0))
        };
        for i in 0..k {
            if robust {
                scalars.push(Lin::var(eps0 + i, 1.0));
                if self.set.is_some() {
                    scalars.push(Lin::var(tau0 + i, 1.0));
                }
            } else {
                let c3 = Lin::constant(leak(i).1).add(&y_of(i, 0, 0).re(), -1.0);
                scalars.push(with_slack(c3, 1.0));
            }
        }
        let a_r = coords(&self.u, &self.problem.a_e);
        let a2 = self.problem.a_e.norm_squared();
        // Sensing gain as a fraction of g_ref = p_max |a|^2.
        let gain_frac = xe.quad(&a_r).scale(1.0 / a2);
        let info = &self.problem.info;
        let prior = info.prior_information()?;
        let g_ref = p.p_max * a2;
        let j_ref = prior + info.per_gain * g_ref;
        let d: [f64; 6] = std::array::from_fn(|i| 1.0 / j_ref[(i, i)].max(1e-300).sqrt());
        let dm = Matrix6::from_fn(|i, j| d[i] * d[j]);
        let j0 = prior.component_mul(&dm);
        let j1 = (info.per_gain * g_ref).component_mul(&dm);
        let mse_ref = j_ref
            .cholesky()
            .map(|c| c.inverse().trace())
            .unwrap_or(1.0)
            .max(1e-300);
        // Diagonal form: T^T J(g) T = I + g diag(lambda); with g = gain_frac g_ref, row j is
        // 1 + gain_frac mu_j (mu_j = g_ref lambda_j); t_j = tau_j / (1 + mu_j) keeps tau O(1).
        let diag = diagonal_information(&prior, &info.per_gain);
        let mu: [f64; 6] = std::array::from_fn(|j| g_ref * diag.1[j]);
        if let Some(s) = slack {
            scalars.push(Lin::var(s, 1.0).add(&Lin::constant(1.0), 1.0));
        } else {
            let mut c4a = Lin::var(tail + 6, 1.0);
            for i in 0..6 {
                let w = match settings.mse_form {
                    MseForm::PaperLmi => d[i] * d[i] / mse_ref,
                    MseForm::Diagonal => diag.0[i] / (1.0 + mu[i]) / mse_ref,
                };
                c4a = c4a.add(&Lin::var(tail + i, 1.0), -w);
            }
            scalars.push(c4a);
        }
        bld.nonneg(&scalars);
        // X >= 0.
        for x in xs.iter().chain(std::iter::once(&xe)) {
            bld.psd_herm(r, |i, j| x.entry(i, j));
        }
        // C3bar per user, congruent with diag(I, 1/|h_be|) and divided by c_i; with
        // LeakageForm::Schur, its r x r Schur complement form.
        for i in (0..k).filter(|_| robust) {
            let kappa = leak(i).1;
            let y = |a: usize, b: usize| y_of(i, a, b);
            let eps = Lin::var(eps0 + i, 1.0);
            let one = Complex::new(1.0, 0.0);
            if let Some((columns, rho)) = &self.set {
                let t = Lin::var(tau0 + i, 1.0);
                let kappa = Lin::constant(kappa);
                set_lmi(&mut bld, r, (columns, *rho), (&kappa, &t, &eps), slack, &y);
                continue;
            }
            if schur {
                // eps I - Y - tau e e^T >= 0 and tau q >= eps^2, q = eps (1 - rho) + kappa
                // (LeakageForm::Schur): the SOC ((tau + q) / 2, (tau - q) / 2, eps).
                let tau = Lin::var(tau0 + i, 1.0);
                bld.psd_herm(r, |a, b| {
                    let mut e = LinC::default().add(&y(a, b), -one);
                    if a == b {
                        e = e.add_real(&eps, 1.0);
                        if let Some(s) = slack {
                            e = e.add_real(&Lin::var(s, 1.0), 1.0);
                        }
                    }
                    if a == 0 && b == 0 {
                        e = e.add_real(&tau, -1.0);
                    }
                    e
                });
                let q = Lin::constant(kappa).add(&eps, 1.0 - s_rel);
                bld.soc(&[
                    tau.clone().add(&q, 1.0).scale(0.5),
                    tau.add(&q, -1.0).scale(0.5),
                    eps,
                ]);
                continue;
            }
            bld.psd_herm(r + 1, |a, b| {
                let mut e = if b < r {
                    let mut e = LinC::default().add(&y(a, b), -one);
                    if a == b {
                        e = e.add_real(&eps, 1.0);
                    }
                    e
                } else if a < r {
                    LinC::default().add(&y(a, 0), -one)
                } else {
                    LinC::default()
                        .add_real(&eps, -s_rel)
                        .add(&y(0, 0), -one)
                        .add_real(&Lin::constant(kappa), 1.0)
                };
                if a == b {
                    if let Some(s) = slack {
                        e = e.add_real(&Lin::var(s, 1.0), 1.0);
                    }
                }
                e
            });
        }
        // C4b: [[D J(g) D, e_i], [e_i^T, tau_i]] >= 0.
        if slack.is_none() && settings.mse_form == MseForm::Diagonal {
            for (j, m) in mu.iter().enumerate() {
                // [[1 + frac mu, 1], [1, t]] congruent with diag((1 + mu)^-1/2, (1 + mu)^1/2).
                let s = 1.0 / (1.0 + m);
                bld.psd_real(2, |a, b| match (a, b) {
                    (0, 0) => Lin::constant(s).add(&gain_frac, m * s),
                    (0, 1) => Lin::constant(1.0),
                    _ => Lin::var(tail + j, 1.0),
                });
            }
        }
        if slack.is_none() && settings.mse_form == MseForm::PaperLmi {
            for i in 0..6 {
                bld.psd_real(7, |a, b| {
                    if b < 6 {
                        Lin::constant(j0[(a, b)]).add(&gain_frac, j1[(a, b)])
                    } else if a < 6 {
                        Lin::constant(if a == i { 1.0 } else { 0.0 })
                    } else {
                        Lin::var(tail + i, 1.0)
                    }
                });
            }
        }

        let mut q = vec![0.0; n];
        q[match slack {
            Some(s) => s,
            None => tail + 6,
        }] = 1.0;
        if slack.is_none() {
            for (x, c) in xs.iter().zip(&self.scale) {
                for (v, coef) in x.trace().t {
                    q[v] += settings.power_tiebreak * c / p.p_max * coef;
                }
            }
        }
        let a = bld.matrix(n);
        let blocks = interior::Blocks::new(&q, &a, &bld.b, &bld.cones);
        let (status, iterations, x, solver) = match attempt {
            Attempt::Interior => {
                let ans = blocks
                    .as_ref()
                    .map(|blocks| interior::solve(blocks, settings.tol, settings.max_iter));
                match ans {
                    Some(ans) => (
                        ans.status,
                        ans.iterations,
                        ans.x,
                        SdpSolver::NormalEquations,
                    ),
                    // A cone it does not take: Clarabel's turn (no run).
                    None => (
                        SolverStatus::Unsolved,
                        0,
                        vec![0.0; n],
                        SdpSolver::NormalEquations,
                    ),
                }
            }
            Attempt::Clarabel(regularisation) => {
                let (status, iterations, x) = run_clarabel(settings, regularisation, &q, &a, &bld)?;
                (status, iterations, x, SdpSolver::Clarabel)
            }
        };
        let to_w = |hv: &HermVar, s: f64| hv.value(&x) * Complex::new(s, 0.0);
        Ok(Solved {
            status,
            solver,
            iterations,
            attempts: 1,
            objective: if phase_one {
                x[tail]
            } else {
                x[tail + 6] * mse_ref
            },
            w: xs
                .iter()
                .zip(&self.scale)
                .map(|(hv, s)| to_w(hv, *s))
                .collect(),
            w_e: to_w(&xe, p.p_max),
            infeasibility: blocks.map_or(f64::NAN, |b| b.infeasibility(&x)),
            basis: self.u.clone(),
            seconds: start.elapsed().as_secs_f64(),
        })
    }
}

/// C3 over the set (the module doc) in r basis coordinates: diag(kappa - t - eps rho'^2, t I_3,
/// eps I_2r) - T^T Y~ T >= 0 with N's `columns`, the residual's block left out where rho' = 0;
/// `slack` (phase one) enters every diagonal entry.
fn set_lmi(
    bld: &mut Builder,
    r: usize,
    (columns, rho): (&[Vec<Complex<f64>>; 3], f64),
    (kappa, t, eps): (&Lin, &Lin, &Lin),
    slack: Option<usize>,
    y: &dyn Fn(usize, usize) -> LinC,
) {
    let unit = |p: usize, z: Complex<f64>| {
        let mut v = vec![Complex::new(0.0, 0.0); r];
        v[p] = z;
        v
    };
    // T's columns as complex vectors: e_0, N's columns, then e_p and j e_p.
    let mut cols = vec![unit(0, Complex::new(1.0, 0.0))];
    cols.extend(columns.iter().cloned());
    if rho > 0.0 {
        cols.extend((0..r).map(|p| unit(p, Complex::new(1.0, 0.0))));
        cols.extend((0..r).map(|p| unit(p, Complex::new(0.0, 1.0))));
    }
    // Re(a^H Y b).
    let form = |a: &[Complex<f64>], b: &[Complex<f64>]| {
        let mut e = LinC::default();
        for (p, ap) in a.iter().enumerate().filter(|(_, z)| z.norm_sqr() > 0.0) {
            for (q, bq) in b.iter().enumerate().filter(|(_, z)| z.norm_sqr() > 0.0) {
                e = e.add(&y(p, q), ap.conj() * bq);
            }
        }
        e.re()
    };
    bld.psd_real(cols.len(), |a, b| {
        let mut e = form(&cols[a], &cols[b]).scale(-1.0);
        if a == b {
            e = match a {
                0 => e.add(kappa, 1.0).add(t, -1.0).add(eps, -rho * rho),
                1..=3 => e.add(t, 1.0),
                _ => e.add(eps, 1.0),
            };
            if let Some(s) = slack {
                e = e.add(&Lin::var(s, 1.0), 1.0);
            }
        }
        e
    });
}

/// Which solver a run of [`Schedule::solve_once`] uses.
#[derive(Debug, Clone, Copy)]
enum Attempt {
    /// The normal-equation interior point.
    Interior,
    /// Clarabel at this static regularisation.
    Clarabel(f64),
}

/// One Clarabel run: status, iterations and its last point.
fn run_clarabel(
    settings: &SdpSettings,
    regularisation: f64,
    q: &[f64],
    a: &CscMatrix<f64>,
    bld: &Builder,
) -> crate::Result<(SolverStatus, u32, Vec<f64>)> {
    let n = q.len();
    let pm = CscMatrix::zeros((n, n));
    // Measured: at a loose tolerance (1e-3) the phase one reports `Solved` with a slack of
    // the wrong sign (0.050 where the slack is -0.0136), so both problems use `tol`.
    let tol = settings.tol;
    let cl = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(settings.max_iter)
        .time_limit(settings.time_limit_s)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .static_regularization_constant(regularisation)
        .direct_solve_method("faer".to_string())
        .max_threads(1)
        .build()
        .map_err(|e| crate::Error::Solver {
            solver: "clarabel sdp",
            message: format!("settings: {e}"),
        })?;
    let mut solver = DefaultSolver::new(&pm, q, a, &bld.b, &bld.cones, cl).map_err(|e| {
        crate::Error::Solver {
            solver: "clarabel sdp",
            message: format!("setup: {e:?}"),
        }
    })?;
    solver.solve();
    let sol = &solver.solution;
    Ok((sol.status, sol.iterations, sol.x.clone()))
}

/// The diagonal form of the posterior information: (c, lambda) with
/// Tr (J0 + g J1)^{-1} = sum_j c_j / (1 + g lambda_j) (see [`MseForm::Diagonal`]).
pub fn diagonal_information(j0: &Matrix6<f64>, j1: &Matrix6<f64>) -> ([f64; 6], [f64; 6]) {
    let Some(chol) = j0.cholesky() else {
        return ([0.0; 6], [0.0; 6]);
    };
    let l = chol.l();
    let linv = l.try_inverse().unwrap_or_else(Matrix6::identity);
    let m = linv * j1 * linv.transpose();
    let eig = ((m + m.transpose()) * 0.5).symmetric_eigen();
    let t = linv.transpose() * eig.eigenvectors;
    let c = std::array::from_fn(|j| t.column(j).norm_squared());
    let lambda = std::array::from_fn(|j| eig.eigenvalues[j].max(0.0));
    (c, lambda)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::ellipsoid::worst_case_over_set;
    use crate::reference::verify::Covariance;
    use isnc_core::allocation::EllipsoidSet;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The set's LMI encodes the two-multiplier S-procedure: the smallest kappa for which it is
    /// feasible (Clarabel, over t and eps) is the reference's bound min_mu psi(mu) over the
    /// same set (`worst_case_over_set`: a golden-section search on the multiplier of the residual
    /// and the exact trust-region problem in z, written independently), and with rho = 0 the
    /// exact maximum over the ellipsoid. In C^16 with the identity basis (r = 16, e_0 = h / |h|).
    #[test]
    fn the_set_lmi_is_the_reference_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(28);
        let mut c = |s: f64| Complex::new(rng.gen_range(-s..s), rng.gen_range(-s..s));
        for case in 0..12 {
            // A leakage form w w^H - gamma Z (Z PSD of rank 3), or a general Hermitian matrix.
            let w = Steering::<f64>::from_fn(|_, _| c(1.0));
            let y: Covariance = if case % 2 == 0 {
                let z = nalgebra::SMatrix::<Complex<f64>, M_TX, 3>::from_fn(|_, _| c(1.0));
                w * w.adjoint() - z * z.adjoint() * Complex::new(0.3, 0.0)
            } else {
                let g = Covariance::from_fn(|_, _| c(1.0));
                (g + g.adjoint()) * Complex::new(0.5, 0.0)
            };
            let m = nalgebra::SMatrix::<Complex<f64>, M_TX, 3>::from_fn(|_, _| c(0.3));
            let rho = if case < 4 { 0.0 } else { 0.02 * case as f64 };
            let set = EllipsoidSet { m, rho };
            let mut e0 = Steering::<f64>::zeros();
            e0[0] = Complex::new(1.0, 0.0);
            let bound = worst_case_over_set(&y, &e0, &set);

            // Variables: kappa, t, eps; minimise kappa.
            let mut bld = Builder::default();
            bld.nonneg(&[Lin::var(1, 1.0), Lin::var(2, 1.0)]);
            let columns: [Vec<Complex<f64>>; 3] =
                std::array::from_fn(|j| m.column(j).iter().copied().collect());
            let one = LinC::default().add_real(&Lin::constant(1.0), 1.0);
            let entry = |a: usize, b: usize| LinC::default().add(&one, y[(a, b)]);
            set_lmi(
                &mut bld,
                M_TX,
                (&columns, rho),
                (&Lin::var(0, 1.0), &Lin::var(1, 1.0), &Lin::var(2, 1.0)),
                None,
                &entry,
            );
            let q = [1.0, 0.0, 0.0];
            let a = bld.matrix(3);
            let settings = SdpSettings::default();
            let (status, _, x) = run_clarabel(&settings, 1e-8, &q, &a, &bld).unwrap();
            assert!(usable(status), "case {case}: {status:?}");
            // Measured: within 1.2e-8 relative on every case.
            assert!(
                (x[0] - bound).abs() <= 1e-6 * bound.abs(),
                "case {case}: LMI {} vs bound {bound}",
                x[0]
            );
        }
    }
}
