//! The paper's robust resource allocation as a semidefinite program (Section III-C), solved by
//! Clarabel: eq. ProblemFormulationRAIII with C1, C2, C3bar (the S-procedure LMI, eq. C3LMI),
//! C4a and C4b, for each candidate schedule of the correlation-sorted users; the slot's answer is
//! argmax Obj(K~) (eq. ProblemFormulation with omega).
//!
//! **Reduced exact formulation** (DESIGN §4). Every W (users' and AN) is restricted to
//! span{h^_be, h_k (k in S)}, with an orthonormal basis U (16 x r, r = K~ + 1) whose first column
//! is e = h^_be / |h^_be|: W = U X U^H, X r x r Hermitian PSD. It is exact: projecting any
//! solution onto the span keeps the SINRs (the h_k are in it), the sensing gain (a ∝ h^_be) and
//! C3 (the worst case over the projected ball is no larger), and lowers the power. The identity
//! of the LMI becomes I_r (the orthogonal complement contributes eps I >= 0). With
//! [`Formulation::Full`], U is a unitary 16 x 16 basis (the paper's formulation as written).
//!
//! **Scaling** (DESIGN §4: unscaled units made Clarabel report `Solved` on wrong answers): user
//! matrices are in units of their minimum power c_k = Gamma sigma_k^2 / |h_k|^2, the AN in units
//! of p_max; C2 is divided by Gamma sigma_k^2; the LMI of user k is taken congruent with
//! diag(I, 1/|h^_be|) and divided by c_k; C4b uses D J D with D = diag(J_ref)^{-1/2} at the
//! largest possible gain g_ref = p_max |a|^2, and the objective is xi / Tr(J_ref^{-1}).
//!
//! **Complex PSD cones.** X = A + jB (B antisymmetric) is PSD iff [[A, -B], [B, A]] is; that real
//! 2r x 2r matrix enters Clarabel's `PSDTriangleConeT` as its svec (upper triangle by columns,
//! off-diagonals times sqrt 2).
//!
//! **Feasibility first** (DESIGN §4: Clarabel never reports infeasibility here, it ends in
//! `NumericalError` after a long time). A schedule is run only if it is certified feasible: by
//! the core's design (any valid allocation is a certificate), or by a phase-one SDP
//! (min s with every constraint relaxed by s; always strictly feasible) when the core fails and
//! the SINR-only power bound (uplink-downlink duality fixed point, monotone from below) does not
//! already exceed p_max. Feasibility is monotone in K~ (dropping a user keeps a solution
//! feasible), which bounds the phase-one work.
//!
//! **C4** enters in an exactly equivalent diagonal form by default ([`MseForm`]); the printed
//! six 7 x 7 LMIs are available and agree (test). The objective carries a tiny tie-break toward
//! minimum user power ([`SdpSettings::power_tiebreak`]) so that the interior point returns the
//! rank-one point of a flat optimal face. Constraints are tightened by [`SDP_MARGIN`].
//!
//! **Answers are verified.** The rank-one beams are the principal eigenvectors (the rank-one
//! ratio lambda_max / Tr is reported); if extraction loses SINR the powers are re-solved for the
//! extracted directions (SINR exact, AN filling the budget); every answer goes through
//! [`crate::verify`] and an answer that fails is no answer. Measured: where the robust leakage
//! of some user is active the relaxed optimum is not exactly rank one (ratio 0.9987-0.9997,
//! `AlmostSolved`), and a few such answers fail C2 by ~1e-4 bit/s/Hz after extraction.

use crate::verify::{self, Covariance, Verification, TOLERANCE};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use isnc_core::allocation::{self, leakage_target, sinr_target, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::channel::Precoders;
use isnc_core::params::{M_E, M_TX};
use isnc_core::K_MAX;
use nalgebra::{Complex, DMatrix, DVector, Matrix6};
use rayon::prelude::*;
use std::time::Instant;

/// Relative margin by which the SDP tightens C1, C2 and C3 so that solver-accuracy answers
/// (`AlmostSolved` is ~5e-5) pass the verifier (whose tolerance is [`TOLERANCE`]).
pub const SDP_MARGIN: f64 = 1e-4;

/// Which space the W matrices live in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Formulation {
    /// span{h^_be, h_k (k in S)}: exact and 100-300x faster (DESIGN §4).
    #[default]
    Reduced,
    /// All of C^16 (the formulation as written; 16 x 16 Hermitian cones).
    Full,
}

/// Which schedules the slot solve runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Schedules {
    /// Every feasible K~ = 0..K (the paper's K + 1 problems, in parallel).
    #[default]
    All,
    /// Descending K~, skipping schedules whose objective bound cannot beat the best so far (the
    /// same argmax; with omega = 0 only the largest feasible K~ is solved).
    Pruned,
}

/// How C4 (Tr C_e\[n\] <= xi) enters the SDP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MseForm {
    /// C4b taken congruent to the basis T = L^{-T} V that whitens J0 = C^{-1}\[n|n-1\] (J0 = L L^T)
    /// and diagonalises L^{-1} J1 L^{-T} = V diag(lambda) V^T: then T^T J(g) T = I + g diag(lambda)
    /// and Tr J(g)^{-1} = sum_j c_j / (1 + g lambda_j), c_j = |T e_j|^2, so C4a/C4b become
    /// xi >= sum_j c_j t_j with the 2 x 2 LMIs [[1 + g lambda_j, 1], [1, t_j]] >= 0. Exactly
    /// equivalent and well conditioned (J1 has rank 4, so D J D is nearly singular).
    #[default]
    Diagonal,
    /// As printed: six 7 x 7 LMIs [[J(g), e_i], [e_i^T, t_i]] >= 0 (Jacobi-scaled by D).
    PaperLmi,
}

/// Settings of the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdpSettings {
    /// Reduced (default) or full formulation.
    pub formulation: Formulation,
    /// All schedules or pruned.
    pub schedules: Schedules,
    /// Clarabel iteration limit.
    pub max_iter: u32,
    /// Clarabel time limit per solve (s).
    pub time_limit_s: f64,
    /// Clarabel gap/feasibility tolerance.
    pub tol: f64,
    /// Solve independent schedules in parallel (rayon).
    pub parallel: bool,
    /// Form of C4.
    pub mse_form: MseForm,
    /// Clarabel's chordal decomposition (no use for these dense cones).
    pub chordal: bool,
    /// Weight delta of the tie-break delta sum_k Tr W_k / p_max added to xi / MSE_ref. The
    /// tracking MSE is nearly flat in the AN gain, so the optimal face of the SDP is wide and
    /// the interior point stops in its middle, where the W_k are not rank one and the extracted
    /// beams lose SINR; the tie-break selects the minimum-power point of the face (rank one).
    /// It moves xi by at most delta x (user power / p_max) relative. 0: the objective as printed.
    pub power_tiebreak: f64,
}

impl Default for SdpSettings {
    fn default() -> Self {
        Self {
            formulation: Formulation::Reduced,
            schedules: Schedules::All,
            max_iter: 200,
            time_limit_s: 120.0,
            tol: 1e-8,
            parallel: true,
            mse_form: MseForm::Diagonal,
            chordal: false,
            power_tiebreak: 1e-3,
        }
    }
}

/// How a schedule's feasibility was decided.
#[derive(Debug, Clone, PartialEq)]
pub enum Feasibility {
    /// The core's design is a valid allocation (certificate).
    Core,
    /// The phase-one SDP reached slack `slack` < 0 (certificate up to its accuracy).
    PhaseOne {
        /// Optimal slack.
        slack: f64,
    },
    /// Infeasible: the SINR-only minimum power already exceeds p_max (lower bound `power`).
    SinrBound {
        /// A lower bound on the users' power (W).
        power: f64,
    },
    /// Infeasible (or at the boundary): the phase-one slack is not negative.
    PhaseOneInfeasible {
        /// Optimal slack.
        slack: f64,
    },
    /// Infeasible because a smaller schedule already is (monotonicity).
    Implied,
    /// The phase-one SDP failed to solve.
    PhaseOneFailed {
        /// Clarabel's status.
        status: SolverStatus,
    },
    /// Not examined (pruned).
    Pruned,
}

impl Feasibility {
    /// Certified feasible.
    pub fn feasible(&self) -> bool {
        matches!(self, Feasibility::Core | Feasibility::PhaseOne { .. })
    }
}

/// The SDP's answer for one schedule.
#[derive(Debug, Clone)]
pub struct SdpOutcome {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solve time (s), setup included.
    pub seconds: f64,
    /// The optimal xi (tracking MSE bound) reported by the solver.
    pub xi: f64,
    /// min over W of lambda_max / Tr W (1 = rank one).
    pub rank_one_ratio: f64,
    /// The user powers were re-solved after extraction.
    pub repaired: bool,
    /// The relaxed covariances (before extraction) pass the verifier.
    pub relaxed_ok: bool,
    /// The extracted beams (indices of the original users).
    pub precoders: Precoders<f64>,
    /// Verdict on the extracted beams.
    pub verification: Verification,
    /// Obj(K~) with the verified MSE.
    pub objective: f64,
}

/// One candidate schedule of a slot.
#[derive(Debug, Clone)]
pub struct ScheduleResult {
    /// K~: the first K~ users in correlation order.
    pub k_tilde: usize,
    /// How feasibility was decided.
    pub feasibility: Feasibility,
    /// The main SDP, if it was run.
    pub sdp: Option<SdpOutcome>,
    /// Seconds spent on the phase-one SDP (0 if none).
    pub phase_one_seconds: f64,
}

/// The reference's answer for a slot.
#[derive(Debug, Clone)]
pub struct SlotResult {
    /// Users by ascending correlation.
    pub order: [usize; K_MAX],
    /// Every candidate schedule K~ = 0..K.
    pub schedules: Vec<ScheduleResult>,
    /// Index (= K~) of the chosen schedule: argmax Obj among verified answers.
    pub best: Option<usize>,
    /// Wall time of the whole slot (s).
    pub seconds: f64,
}

impl SlotResult {
    /// The chosen verified answer.
    pub fn allocation(&self) -> Option<&SdpOutcome> {
        self.best
            .and_then(|k| self.schedules.get(k))
            .and_then(|s| s.sdp.as_ref())
    }
}

// ---------------------------------------------------------------------------------------------
// Affine forms over the solver variables.

/// const + sum coef x[var] (real).
#[derive(Debug, Clone, Default)]
struct Lin {
    c: f64,
    t: Vec<(usize, f64)>,
}

impl Lin {
    fn constant(c: f64) -> Self {
        Self { c, t: Vec::new() }
    }
    fn var(i: usize, coef: f64) -> Self {
        Self {
            c: 0.0,
            t: vec![(i, coef)],
        }
    }
    fn add(mut self, o: &Lin, s: f64) -> Self {
        self.c += s * o.c;
        self.t.extend(o.t.iter().map(|(i, v)| (*i, v * s)));
        self
    }
    fn scale(mut self, s: f64) -> Self {
        self.c *= s;
        for t in &mut self.t {
            t.1 *= s;
        }
        self
    }
}

/// const + sum coef x[var] (complex coefficients, real variables).
#[derive(Debug, Clone, Default)]
struct LinC {
    c: Complex<f64>,
    t: Vec<(usize, Complex<f64>)>,
}

impl LinC {
    fn add(mut self, o: &LinC, s: Complex<f64>) -> Self {
        self.c += s * o.c;
        self.t.extend(o.t.iter().map(|(i, v)| (*i, v * s)));
        self
    }
    fn add_real(mut self, o: &Lin, s: f64) -> Self {
        self.c += Complex::new(s * o.c, 0.0);
        self.t
            .extend(o.t.iter().map(|(i, v)| (*i, Complex::new(v * s, 0.0))));
        self
    }
    fn re(&self) -> Lin {
        Lin {
            c: self.c.re,
            t: self.t.iter().map(|(i, v)| (*i, v.re)).collect(),
        }
    }
    fn im(&self) -> Lin {
        Lin {
            c: self.c.im,
            t: self.t.iter().map(|(i, v)| (*i, v.im)).collect(),
        }
    }
    fn conj(mut self) -> Self {
        self.c = self.c.conj();
        for t in &mut self.t {
            t.1 = t.1.conj();
        }
        self
    }
}

/// An r x r Hermitian matrix variable: r diagonal reals, then (re, im) per pair i < j.
#[derive(Debug, Clone, Copy)]
struct HermVar {
    base: usize,
    r: usize,
}

impl HermVar {
    fn len(r: usize) -> usize {
        r * r
    }
    fn pair(&self, i: usize, j: usize) -> usize {
        // index of (i, j), i < j, among the pairs ordered by j then i
        self.base + self.r + 2 * (j * (j - 1) / 2 + i)
    }
    fn entry(&self, i: usize, j: usize) -> LinC {
        let one = Complex::new(1.0, 0.0);
        let jj = Complex::new(0.0, 1.0);
        if i == j {
            LinC {
                c: Complex::new(0.0, 0.0),
                t: vec![(self.base + i, one)],
            }
        } else if i < j {
            let p = self.pair(i, j);
            LinC {
                c: Complex::new(0.0, 0.0),
                t: vec![(p, one), (p + 1, jj)],
            }
        } else {
            self.entry(j, i).conj()
        }
    }
    fn trace(&self) -> Lin {
        Lin {
            c: 0.0,
            t: (0..self.r).map(|i| (self.base + i, 1.0)).collect(),
        }
    }
    /// v^H X v.
    fn quad(&self, v: &[Complex<f64>]) -> Lin {
        let mut t = Vec::with_capacity(self.r * self.r);
        for i in 0..self.r {
            t.push((self.base + i, v[i].norm_sqr()));
            for j in (i + 1)..self.r {
                let z = v[i].conj() * v[j];
                let p = self.pair(i, j);
                t.push((p, 2.0 * z.re));
                t.push((p + 1, -2.0 * z.im));
            }
        }
        Lin { c: 0.0, t }
    }
    fn value(&self, x: &[f64]) -> DMatrix<Complex<f64>> {
        DMatrix::from_fn(self.r, self.r, |i, j| {
            let e = self.entry(i, j);
            e.t.iter().fold(e.c, |acc, (k, v)| acc + v * x[*k])
        })
    }
}

/// Rows of Clarabel's A x + s = b, s in the cones.
#[derive(Default)]
struct Builder {
    rows: usize,
    ti: Vec<usize>,
    tj: Vec<usize>,
    tv: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Builder {
    fn row(&mut self, l: &Lin, s: f64) {
        // s_row = s * l(x) = b - A x  ->  b = s c, A = -s coef
        self.b.push(s * l.c);
        for (j, v) in &l.t {
            if *v != 0.0 {
                self.ti.push(self.rows);
                self.tj.push(*j);
                self.tv.push(-s * v);
            }
        }
        self.rows += 1;
    }
    fn nonneg(&mut self, forms: &[Lin]) {
        if forms.is_empty() {
            return;
        }
        for f in forms {
            self.row(f, 1.0);
        }
        self.cones
            .push(SupportedConeT::NonnegativeConeT(forms.len()));
    }
    /// A real symmetric n x n affine matrix (upper entries) is PSD.
    fn psd_real(&mut self, n: usize, entry: impl Fn(usize, usize) -> Lin) {
        let sqrt2 = std::f64::consts::SQRT_2;
        for q in 0..n {
            for p in 0..=q {
                self.row(&entry(p, q), if p == q { 1.0 } else { sqrt2 });
            }
        }
        self.cones.push(SupportedConeT::PSDTriangleConeT(n));
    }
    /// A Hermitian n x n affine matrix (entry(i, j) for i <= j) is PSD, via its real embedding.
    fn psd_herm(&mut self, n: usize, entry: impl Fn(usize, usize) -> LinC) {
        let get = |i: usize, j: usize| {
            if i <= j {
                entry(i, j)
            } else {
                entry(j, i).conj()
            }
        };
        self.psd_real(2 * n, |p, q| {
            if q < n {
                get(p, q).re()
            } else if p >= n {
                get(p - n, q - n).re()
            } else {
                get(p, q - n).im().scale(-1.0)
            }
        });
    }
    fn matrix(&self, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(
            self.rows,
            n,
            self.ti.clone(),
            self.tj.clone(),
            self.tv.clone(),
        )
    }
}

// ---------------------------------------------------------------------------------------------
// The schedule's SDP.

/// Orthonormal basis of span{e, vecs} starting with e (Gram-Schmidt, twice).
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

fn coords(u: &[Steering<f64>], v: &Steering<f64>) -> Vec<Complex<f64>> {
    u.iter().map(|b| b.dotc(v)).collect()
}

/// What a solve of one schedule's SDP returns (before extraction).
struct Solved {
    status: SolverStatus,
    iterations: u32,
    objective: f64,
    w: Vec<DMatrix<Complex<f64>>>,
    w_e: DMatrix<Complex<f64>>,
    basis: Vec<Steering<f64>>,
    user_scale: Vec<f64>,
}

/// The schedule problem data shared by the main and phase-one SDPs.
struct Schedule<'a> {
    problem: &'a SlotProblem<f64>,
    users: Vec<usize>,
    u: Vec<Steering<f64>>,
    g: Vec<Vec<Complex<f64>>>,
    scale: Vec<f64>,
    r: usize,
}

impl<'a> Schedule<'a> {
    fn new(problem: &'a SlotProblem<f64>, users: &[usize], formulation: Formulation) -> Self {
        let hs: Vec<Steering<f64>> = users.iter().map(|&k| problem.h[k]).collect();
        let u = basis(&problem.h_be, &hs, formulation == Formulation::Full);
        let g = hs.iter().map(|h| coords(&u, h)).collect();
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
        }
    }

    /// Builds and solves the SDP. `phase_one`: minimise the common slack s of C1, C2 and the
    /// LMIs instead of xi (no C4).
    fn solve(&self, settings: &SdpSettings, phase_one: bool) -> crate::Result<Solved> {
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
        let eps0 = (k + 1) * nh;
        let tail = eps0 + k;
        let (n, slack) = if phase_one {
            (tail + 1, Some(tail))
        } else {
            (tail + 7, None)
        };
        let with_slack = |l: Lin, coef: f64| match slack {
            Some(s) => l.add(&Lin::var(s, coef), 1.0),
            None => l,
        };

        let mut bld = Builder::default();
        // Scalar constraints: C1, C2 (k), eps >= 0 (k), C4a; phase one: s >= -1.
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
        for i in 0..k {
            scalars.push(Lin::var(eps0 + i, 1.0));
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
        // C3bar per user, congruent with diag(I, 1/|h_be|) and divided by c_i.
        for (i, x) in xs.iter().enumerate() {
            let ci = self.scale[i];
            let beta = gamma * p.p_max / ci;
            let kappa = gamma * p.noise_eve / (M_E as f64 * hn2 * ci);
            let y =
                |a: usize, b: usize| x.entry(a, b).add(&xe.entry(a, b), Complex::new(-beta, 0.0));
            let eps = Lin::var(eps0 + i, 1.0);
            let one = Complex::new(1.0, 0.0);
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
        let pm = CscMatrix::zeros((n, n));
        let cl = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(settings.max_iter)
            .time_limit(settings.time_limit_s)
            .tol_gap_abs(settings.tol)
            .tol_gap_rel(settings.tol)
            .tol_feas(settings.tol)
            .direct_solve_method("faer".to_string())
            .max_threads(1)
            .chordal_decomposition_enable(settings.chordal)
            .build()
            .map_err(|e| crate::Error::Solver {
                solver: "clarabel sdp",
                message: format!("settings: {e}"),
            })?;
        let mut solver = DefaultSolver::new(&pm, &q, &a, &bld.b, &bld.cones, cl).map_err(|e| {
            crate::Error::Solver {
                solver: "clarabel sdp",
                message: format!("setup: {e:?}"),
            }
        })?;
        solver.solve();
        let sol = &solver.solution;
        let x = &sol.x;
        let to_w = |hv: &HermVar, s: f64| hv.value(x) * Complex::new(s, 0.0);
        Ok(Solved {
            status: sol.status,
            iterations: sol.iterations,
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
            basis: self.u.clone(),
            user_scale: self.scale.clone(),
        })
    }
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

/// U X U^H.
fn lift(u: &[Steering<f64>], x: &DMatrix<Complex<f64>>) -> Covariance {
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
    if lmax <= 0.0 {
        return (Steering::zeros(), 1.0);
    }
    let v = eig.eigenvectors.column(top);
    let mut w = Steering::zeros();
    for (i, ui) in u.iter().enumerate() {
        w += ui * v[i];
    }
    (w * Complex::new(lmax.sqrt(), 0.0), lmax / pos)
}

/// Re-solves the powers for the extracted directions: user powers p(p_e) = p0 + p_e p1 meet
/// every SINR at Gamma (1 + SDP_MARGIN) exactly ((diag(|h_k^H u_k|^2) - Gamma' F) p =
/// Gamma' (p_e |h_k^H u_e|^2 + sigma^2)), and the AN power p_e fills the budget
/// sum p + p_e = p_max (1 - SDP_MARGIN). `None` if the directions admit no such powers.
fn repair(
    problem: &SlotProblem<f64>,
    pre: &Precoders<f64>,
    users: &[usize],
) -> Option<Precoders<f64>> {
    let p = &problem.params;
    let g = sinr_target(p) * (1.0 + SDP_MARGIN);
    let budget = p.p_max * (1.0 - SDP_MARGIN);
    let unit = |w: &Steering<f64>| {
        let n = w.norm();
        if n > 0.0 {
            w / Complex::new(n, 0.0)
        } else {
            *w
        }
    };
    let k = users.len();
    let dirs: Vec<Steering<f64>> = users.iter().map(|&u| unit(&pre.w[u])).collect();
    let an = unit(&pre.w_e);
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
        r1[i] = g * h.dotc(&an).norm_sqr();
    }
    let lu = m.lu();
    let p0 = lu.solve(&r0)?;
    let p1 = lu.solve(&r1)?;
    if p0.iter().chain(p1.iter()).any(|x| x.is_nan() || *x < 0.0) {
        return None;
    }
    let p_e = (budget - p0.sum()) / (1.0 + p1.sum());
    if p_e.is_nan() || p_e < 0.0 {
        return None;
    }
    let mut out = *pre;
    for (j, &uj) in users.iter().enumerate() {
        out.w[uj] = dirs[j] * Complex::new((p0[j] + p_e * p1[j]).sqrt(), 0.0);
    }
    out.w_e = an * Complex::new(p_e.sqrt(), 0.0);
    Some(out)
}

/// Solves the main SDP of schedule K~ = `k_tilde` and extracts, repairs and verifies its answer.
pub fn solve_schedule(
    problem: &SlotProblem<f64>,
    k_tilde: usize,
    settings: &SdpSettings,
) -> crate::Result<SdpOutcome> {
    let order = problem.correlation_order();
    let users: Vec<usize> = order.iter().take(k_tilde).copied().collect();
    let start = Instant::now();
    let sched = Schedule::new(problem, &users, settings.formulation);
    let solved = sched.solve(settings, false)?;
    let seconds = start.elapsed().as_secs_f64();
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
    let _ = &solved.user_scale;
    let relaxed = verify::verify_covariances(
        problem,
        &pre.served,
        &wk,
        &lift(&solved.basis, &solved.w_e),
        TOLERANCE,
    );
    let mut verification = verify::verify(problem, &pre, TOLERANCE);
    let mut repaired = false;
    if !verification.ok() && verification.users.iter().any(|u| !u.sinr_ok) {
        if let Some(fixed) = repair(problem, &pre, &users) {
            let v = verify::verify(problem, &fixed, TOLERANCE);
            if v.ok() {
                pre = fixed;
                verification = v;
                repaired = true;
            }
        }
    }
    let objective = allocation::objective(&problem.params, k_tilde, verification.mse);
    Ok(SdpOutcome {
        status: solved.status,
        iterations: solved.iterations,
        seconds,
        xi: solved.objective,
        rank_one_ratio: ratio,
        repaired,
        relaxed_ok: relaxed.ok(),
        precoders: pre,
        verification,
        objective,
    })
}

/// Whether the solver's status carries a solution.
pub fn usable(status: SolverStatus) -> bool {
    matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// SINR-only minimum user power for the schedule (no AN, no leakage): the uplink-downlink
/// duality fixed point lambda_k = 1 / ((1 + 1/Gamma) h_k^H (I + sum_j lambda_j h_j h_j^H)^{-1}
/// h_k) with h normalised by the noise, iterated from 0 (monotone increasing, so every iterate
/// is a lower bound on the minimum power sum lambda). Stops once the bound exceeds `cap`.
pub fn sinr_power_bound(problem: &SlotProblem<f64>, users: &[usize], cap: f64) -> f64 {
    let p = &problem.params;
    let g = sinr_target(p);
    let hs: Vec<Steering<f64>> = users
        .iter()
        .map(|&k| problem.h[k] / Complex::new(p.noise_user.sqrt(), 0.0))
        .collect();
    let mut lambda = vec![0.0; hs.len()];
    let mut total = 0.0;
    for _ in 0..2000 {
        let mut m = Covariance::identity();
        for (l, h) in lambda.iter().zip(&hs) {
            m += h * h.adjoint() * Complex::new(*l, 0.0);
        }
        let Some(chol) = m.cholesky() else {
            return f64::INFINITY;
        };
        let next: Vec<f64> = hs
            .iter()
            .map(|h| 1.0 / ((1.0 + 1.0 / g) * h.dotc(&chol.solve(h)).re))
            .collect();
        let new_total: f64 = next.iter().sum();
        lambda = next;
        let done = (new_total - total).abs() <= 1e-12 * new_total;
        total = new_total;
        if total > cap || done {
            break;
        }
    }
    total
}

/// The phase-one SDP of schedule K~ = `k_tilde`: min s such that C1 + s >= 0, C2 + s >= 0 and
/// LMI_k + s I >= 0 (normalised units), s >= -1. Always strictly feasible; the schedule is
/// feasible iff s* < 0. Returns Clarabel's status and s*.
pub fn phase_one(
    problem: &SlotProblem<f64>,
    k_tilde: usize,
    settings: &SdpSettings,
) -> crate::Result<(SolverStatus, f64)> {
    let order = problem.correlation_order();
    let users: Vec<usize> = order.iter().take(k_tilde).copied().collect();
    let solved = Schedule::new(problem, &users, settings.formulation).solve(settings, true)?;
    Ok((solved.status, solved.objective))
}

/// Decides the feasibility of schedule K~ = `k_tilde` without the main SDP where possible.
pub fn precheck(
    problem: &SlotProblem<f64>,
    k_tilde: usize,
    settings: &SdpSettings,
) -> crate::Result<(Feasibility, f64)> {
    if allocation::allocate_schedule(problem, k_tilde)?.is_some() {
        return Ok((Feasibility::Core, 0.0));
    }
    let order = problem.correlation_order();
    let users: Vec<usize> = order.iter().take(k_tilde).copied().collect();
    let bound = sinr_power_bound(problem, &users, problem.params.p_max);
    if bound > problem.params.p_max {
        return Ok((Feasibility::SinrBound { power: bound }, 0.0));
    }
    let start = Instant::now();
    let (status, slack) = phase_one(problem, k_tilde, settings)?;
    let secs = start.elapsed().as_secs_f64();
    if !usable(status) {
        return Ok((Feasibility::PhaseOneFailed { status }, secs));
    }
    Ok((
        if slack < -1e-7 {
            Feasibility::PhaseOne { slack }
        } else {
            Feasibility::PhaseOneInfeasible { slack }
        },
        secs,
    ))
}

/// The reference allocation of one slot: feasibility of every candidate schedule, the SDP of the
/// feasible ones (all, or pruned by the objective bound), argmax Obj over verified answers.
pub fn solve_slot(problem: &SlotProblem<f64>, settings: &SdpSettings) -> crate::Result<SlotResult> {
    problem.validate()?;
    let start = Instant::now();
    let order = problem.correlation_order();
    let k_max = problem.params.users.min(K_MAX);
    // Feasibility, ascending; the first infeasible K~ implies all larger ones.
    let mut feas: Vec<(Feasibility, f64)> = Vec::with_capacity(k_max + 1);
    // Core certificates first (cheap): the largest core-feasible K~ makes all smaller feasible.
    let core_ok: Vec<bool> = (0..=k_max)
        .map(|k| allocation::allocate_schedule(problem, k).map(|a| a.is_some()))
        .collect::<Result<_, _>>()?;
    let top_core = core_ok.iter().rposition(|x| *x).unwrap_or(0);
    let mut infeasible_from = None;
    for k in 0..=k_max {
        if k <= top_core {
            feas.push((Feasibility::Core, 0.0));
            continue;
        }
        if infeasible_from.is_some() {
            feas.push((Feasibility::Implied, 0.0));
            continue;
        }
        let f = precheck(problem, k, settings)?;
        if !f.0.feasible() {
            infeasible_from = Some(k);
        }
        feas.push(f);
    }
    let feasible: Vec<usize> = (0..=k_max).filter(|&k| feas[k].0.feasible()).collect();
    let run = |k: usize| solve_schedule(problem, k, settings);
    let mut outcomes: Vec<Option<SdpOutcome>> = vec![None; k_max + 1];
    match settings.schedules {
        Schedules::All => {
            let results: Vec<(usize, crate::Result<SdpOutcome>)> = if settings.parallel {
                // Largest first: they take longest.
                let mut ks = feasible.clone();
                ks.reverse();
                ks.par_iter().map(|&k| (k, run(k))).collect()
            } else {
                feasible.iter().rev().map(|&k| (k, run(k))).collect()
            };
            for (k, r) in results {
                outcomes[k] = Some(r?);
            }
        }
        Schedules::Pruned => {
            let w = problem.params.omega;
            let g_ref = problem.params.p_max * problem.a_e.norm_squared();
            let mse_lb = problem.info.mse(g_ref)?;
            let mut best = f64::NEG_INFINITY;
            for &k in feasible.iter().rev() {
                let bound = allocation::objective(&problem.params, k, mse_lb);
                if bound <= best && w >= 0.0 {
                    feas[k].0 = Feasibility::Pruned;
                    continue;
                }
                let o = run(k)?;
                if o.verification.ok() {
                    best = best.max(o.objective);
                }
                outcomes[k] = Some(o);
            }
        }
    }
    let schedules: Vec<ScheduleResult> = feas
        .into_iter()
        .zip(outcomes)
        .enumerate()
        .map(|(k, ((f, t), sdp))| ScheduleResult {
            k_tilde: k,
            feasibility: f,
            sdp,
            phase_one_seconds: t,
        })
        .collect();
    let best = schedules
        .iter()
        .filter_map(|s| {
            s.sdp
                .as_ref()
                .filter(|o| o.verification.ok())
                .map(|o| (s.k_tilde, o.objective))
        })
        .fold(None, |acc: Option<(usize, f64)>, (k, o)| match acc {
            Some((_, bo)) if bo >= o => acc,
            _ => Some((k, o)),
        })
        .map(|(k, _)| k);
    Ok(SlotResult {
        order,
        schedules,
        best,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use crate::slot_file::{synthetic, SlotSpec};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::path::Path;

    fn slot(seed: u64, chase: f64, scale: f64) -> SlotProblem<f64> {
        let s = Scenario::preset("paper").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let spec = SlotSpec {
            chase,
            sigma_scale: scale,
        };
        synthetic(&s, &spec, &mut rng)
            .unwrap()
            .to_problem(Path::new("t"))
            .unwrap()
    }

    #[test]
    fn reduced_equals_full_on_small_schedules() {
        let p = slot(3, 0.5, 0.1);
        let reduced = SdpSettings::default();
        let full = SdpSettings {
            formulation: Formulation::Full,
            ..reduced
        };
        for k in 1..=2 {
            let a = solve_schedule(&p, k, &reduced).unwrap();
            let b = solve_schedule(&p, k, &full).unwrap();
            assert!(
                usable(a.status) && usable(b.status),
                "{:?} {:?}",
                a.status,
                b.status
            );
            assert!(a.verification.ok() && b.verification.ok());
            let rel = (a.xi - b.xi).abs() / b.xi;
            assert!(rel < 1e-5, "K~ = {k}: reduced {} full {}", a.xi, b.xi);
            // The solver's xi is the verified MSE of the extracted beams (rank one).
            assert!((a.xi / a.verification.mse - 1.0).abs() < 1e-5);
            assert!(a.rank_one_ratio > 0.999, "{}", a.rank_one_ratio);
        }
    }

    #[test]
    fn printed_c4b_agrees_with_the_diagonal_form() {
        let p = slot(4, 0.95, 0.01);
        let diag = SdpSettings::default();
        let paper = SdpSettings {
            mse_form: MseForm::PaperLmi,
            ..diag
        };
        for k in 0..=2 {
            let a = solve_schedule(&p, k, &diag).unwrap();
            let b = solve_schedule(&p, k, &paper).unwrap();
            assert!(a.verification.ok() && b.verification.ok());
            let rel = (a.verification.mse - b.verification.mse).abs() / a.verification.mse;
            assert!(
                rel < 1e-4,
                "K~ = {k}: {} vs {}",
                a.verification.mse,
                b.verification.mse
            );
        }
        let (c, l) = diagonal_information(&p.info.prior_information().unwrap(), &p.info.per_gain);
        for g in [0.0, 0.3, 7.0] {
            let direct = p.info.mse(g).unwrap();
            let diag: f64 = (0..6).map(|j| c[j] / (1.0 + g * l[j])).sum();
            assert!((direct / diag - 1.0).abs() < 1e-7, "{direct} vs {diag}");
        }
    }

    #[test]
    fn sdp_beats_or_ties_the_core_and_is_verified() {
        for (seed, chase, scale) in [(5, 0.5, 0.1), (6, 0.1, 0.5), (7, -0.95, 0.01)] {
            let p = slot(seed, chase, scale);
            for k in [1, 4] {
                let Some(core) = allocation::allocate_schedule(&p, k).unwrap() else {
                    continue;
                };
                let o = solve_schedule(&p, k, &SdpSettings::default()).unwrap();
                assert!(o.verification.ok(), "{:?}", o.verification.violations());
                assert!(
                    o.verification.mse <= core.mse * (1.0 + 1e-6),
                    "seed {seed} K~ = {k}: sdp {} core {}",
                    o.verification.mse,
                    core.mse
                );
            }
        }
    }

    #[test]
    fn phase_one_and_sinr_bound_decide_feasibility() {
        let p = slot(8, 0.5, 0.1);
        let st = SdpSettings::default();
        let (status, slack) = phase_one(&p, 3, &st).unwrap();
        assert!(usable(status));
        assert!(slack < 0.0, "{slack}");
        // A budget of 1e-6 W cannot serve anyone.
        let mut q = p;
        q.params.p_max = 1e-6;
        let order = q.correlation_order();
        let bound = sinr_power_bound(&q, &order[..3], q.params.p_max);
        assert!(bound > q.params.p_max);
        let (status, slack) = phase_one(&q, 3, &st).unwrap();
        assert!(usable(status));
        assert!(slack > 0.0, "{slack}");
        assert!(matches!(
            precheck(&q, 3, &st).unwrap().0,
            Feasibility::SinrBound { .. }
        ));
        // The SINR-only bound never exceeds the power the core's design needs.
        let core = allocation::allocate_schedule(&p, 5).unwrap().unwrap();
        let user_power: f64 = (0..K_MAX)
            .filter(|&k| core.precoders.served[k])
            .map(|k| core.precoders.w[k].norm_squared())
            .sum();
        let order = p.correlation_order();
        assert!(sinr_power_bound(&p, &order[..5], f64::INFINITY) <= user_power);
    }
}
