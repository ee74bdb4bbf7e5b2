//! The paper's robust resource allocation as a semidefinite program (Section III-C), solved by
//! a normal-equation interior point (`interior`, Clarabel as its fallback and cross-check,
//! [`SdpSolver`]): eq. ProblemFormulationRAIII with C1, C2, C3bar (the S-procedure LMI, eq. C3LMI),
//! C4a and C4b, for the candidate schedules of the correlation-sorted users; the slot's answer
//! is argmax Obj(K~) (eq. ProblemFormulation with omega) over the schedules with a verified
//! allocation.
//!
//! * `model`: affine forms and the rows of Clarabel's cones (complex PSD cones as their real
//!   embedding).
//! * `formulation`: the SDP of one schedule and its phase one.
//! * `interior`: the normal-equation interior point (every cone a PSD block, the cones
//!   eliminated, the block-arrow normal matrix factored sparse with the C2 rows as a low-rank
//!   term).
//! * `recovery`: from the SDP's answer to a verified allocation (rank-one extraction, power
//!   repair for SINR and leakage, Gaussian randomisation, the phase-one point, the core's design).
//! * `search`: the schedules a slot solves and what decides each.
//!
//! **Reduced exact formulation** (docs/design.md §4). Every W (users' and AN) is restricted to
//! span{h^_be, h_k (k in S)}, with an orthonormal basis U (16 x r, r = K~ + 1) whose first column
//! is e = h^_be / |h^_be|: W = U X U^H, X r x r Hermitian PSD. It is exact: projecting any
//! solution onto the span keeps the SINRs (the h_k are in it), the sensing gain (a ∝ h^_be) and
//! C3 (the worst case over the projected ball is no larger), and lowers the power. The identity
//! of the LMI becomes I_r (the orthogonal complement contributes eps I >= 0). With
//! [`Formulation::Full`], U is a unitary 16 x 16 basis (the paper's formulation as written; a
//! cross-check, agreeing to 1e-6 relative in the tests).
//!
//! **Scaling** (docs/design.md §4: unscaled units made Clarabel report `Solved` on wrong answers):
//! user matrices are in units of their minimum power c_k = Gamma sigma_k^2 / |h_k|^2, the AN in
//! units of p_max; C2 is divided by Gamma sigma_k^2; the LMI of user k is taken congruent with
//! diag(I, 1/|h^_be|) and divided by c_k; C4b uses D J D with D = diag(J_ref)^{-1/2} at the
//! largest possible gain g_ref = p_max |a|^2, and the objective is xi / Tr(J_ref^{-1}).
//!
//! **C4** enters in an exactly equivalent diagonal form by default ([`MseForm`]); the printed
//! six 7 x 7 LMIs are available and agree (test). **C3bar** enters as the Schur complement of
//! a congruent form of eq. C3LMI, an r x r LMI and a 3-dimensional rotated second-order cone
//! per user ([`LeakageForm`], exactly equivalent, ~30 % cheaper per iteration); the printed
//! (r + 1) x (r + 1) LMI is available and agrees (test). With sigma_h^2 = 0 (GS: the wiretap
//! channel known) the error ball is a point and the LMI holds only in the limit eps -> infinity
//! (no optimum is attained: both solvers failed on such problems); C3bar is then C3 at the
//! nominal channel, one scalar row per user (exactly). A problem robust over the covariance's
//! set (ISNC-E, [`SlotProblem::set`](isnc_core::allocation::SlotProblem::set)) takes C3 over
//! that set as its two-multiplier S-procedure LMI in the real variables (1, z, Re r, Im r),
//! with M's columns in the basis so that the reduction stays exact (`formulation`'s module
//! doc). The objective carries a tiny tie-break toward minimum user power
//! ([`SdpSettings::power_tiebreak`]) so that the interior point returns the rank-one point of a
//! flat optimal face. Constraints are tightened by [`SDP_MARGIN`].
//!
//! **Answers are verified; a solver's word is not an answer.** Every allocation the reference
//! returns passed [`crate::reference::verify`]. Where the extracted beams fail it (measured: where a user's
//! robust leakage is active the relaxed optimum is not exactly rank one, ratio 0.99-0.9997, and
//! the rank-one AN loses the jamming of the other directions), `recovery` tries the other
//! paths before a schedule is given up. A solver failure decides nothing ([`Unknown`]);
//! infeasibility needs a certificate ([`Infeasible`]).

pub(crate) mod formulation;
mod interior;
pub(crate) mod model;
pub(crate) mod recovery;
pub(crate) mod search;

pub use formulation::diagonal_information;
pub use recovery::{solve_schedule, Source};
pub use search::{
    phase_one, phase_one_of, sinr_power_bound, solve_slot, solve_slot_from, subset_users,
};

use crate::reference::verify::Verification;
use clarabel::solver::SolverStatus;
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;

/// Relative margin by which the SDP tightens C1, C2 and C3 so that solver-accuracy answers
/// (`AlmostSolved` is ~5e-5) pass the verifier (whose tolerance is [`crate::reference::verify::TOLERANCE`]).
pub const SDP_MARGIN: f64 = 1e-4;

/// Phase-one slack below which a schedule counts as feasible (normalised units; above it, at
/// the boundary or beyond, as infeasible).
pub const PHASE_ONE_FEASIBLE: f64 = -1e-7;

/// Which space the W matrices live in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Formulation {
    /// span{h^_be, h_k (k in S)}: exact and 100-300x faster (docs/design.md §4).
    #[default]
    Reduced,
    /// All of C^16 (the formulation as written; 16 x 16 Hermitian cones).
    Full,
}

/// Which interior point solves the SDPs (the same problem, built once by `model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SdpSolver {
    /// The normal-equation interior point of this module (every cone a real PSD block, the
    /// cones eliminated into the normal equations, factored dense or, from 300 variables,
    /// sparse with the C2 rows as a low-rank term); a run that ends without a usable status is
    /// run again by Clarabel.
    #[default]
    NormalEquations,
    /// Clarabel only (its sparse LDL of the whole KKT system).
    Clarabel,
}

/// Which schedules the slot solve runs the main SDP on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Schedules {
    /// Only those that can still win: the largest schedule with a verified allocation (found by
    /// a search over K~, feasibility being monotone), and the smaller ones whose objective bound
    /// Obj(K~, MSE at full AN power) beats it (none with omega = 0). The same argmax as
    /// [`Schedules::All`].
    #[default]
    Search,
    /// Every feasible K~ (the paper's K + 1 problems, in parallel).
    All,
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

/// How C3bar (the S-procedure LMI of eq. C3LMI, per user) enters the SDP.
///
/// In the scaled units of the module doc, user k's LMI is M = D - E^H Y E >= 0 with
/// Y = X_k - beta X_e (r x r), E = \[I, e\], D = diag(eps I, kappa - eps rho) and rho =
/// sigma_h^2 / |h^_be|^2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LeakageForm {
    /// Congruent with T = \[\[I, -e\], \[0, 1\]\] (E T = \[I, 0\]): T^H M T = \[\[eps I - Y, -eps e\],
    /// \[-eps e^T, q\]\] with q = eps (1 - rho) + kappa. On the feasible set q > 0 (q = 0 would
    /// force eps = 0 and then q = kappa > 0), so by the Schur complement M >= 0 iff
    /// eps I - Y - tau e e^T >= 0 for some tau with tau q >= eps^2, q >= 0 (a 3-dimensional
    /// rotated second-order cone; tau = eps^2 / q at equality). Exactly equivalent, and the LMI
    /// is r x r instead of (r + 1) x (r + 1): at K~ = 10 its real embedding has 253 svec entries
    /// instead of 300, the KKT factor 4.41 M nonzeros instead of 5.73 M, and an iteration costs
    /// ~30 % less (measured). In the phase one the slack enters the r x r block's diagonal: a
    /// different normalisation of the relaxation than [`LeakageForm::Printed`]'s (other slack
    /// values), the same rule (s* < 0 iff strictly feasible).
    #[default]
    Schur,
    /// The (r + 1) x (r + 1) LMI as printed (eq. C3LMI; a cross-check, the tests compare).
    Printed,
}

/// Settings of the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdpSettings {
    /// Reduced (default) or full formulation.
    pub formulation: Formulation,
    /// Which interior point solves the SDPs.
    pub solver: SdpSolver,
    /// Which schedules get the main SDP.
    pub schedules: Schedules,
    /// Iteration limit of each solver run.
    pub max_iter: u32,
    /// Clarabel time limit per solve (s; default none: a wall-time limit would make the answer
    /// depend on the machine's load, the iteration limit bounds every solve; the normal-equation
    /// interior point has only the iteration limit).
    pub time_limit_s: f64,
    /// Gap/feasibility tolerance of each solver run (Clarabel's meaning).
    pub tol: f64,
    /// Solve independent problems in parallel (rayon).
    pub parallel: bool,
    /// Form of C4.
    pub mse_form: MseForm,
    /// Form of C3bar.
    pub leakage_form: LeakageForm,
    /// Weight delta of the tie-break delta sum_k Tr W_k / p_max added to xi / MSE_ref. The
    /// tracking MSE is nearly flat in the AN gain, so the optimal face of the SDP is wide and
    /// the interior point stops in its middle, where the W_k are not rank one and the extracted
    /// beams lose SINR; the tie-break selects the minimum-power point of the face (rank one).
    /// It moves xi by at most delta x (user power / p_max) relative. 0: the objective as printed.
    pub power_tiebreak: f64,
    /// Gaussian randomisations tried when no extracted or repaired answer verifies.
    pub randomisations: usize,
    /// Clarabel's static regularisation of the KKT system (its default, 1e-8).
    pub static_regularisation: f64,
    /// The static regularisation of the one retry of a run that ended without a usable status
    /// (a larger one; not above [`Self::static_regularisation`]: no retry).
    pub retry_regularisation: f64,
    /// Run the main SDP of the lower bound K_lo alongside the first probe (with
    /// [`Self::parallel`]; `search`'s step 3): one round on the usual slot, where the core
    /// reaches K~*, at the price of a wasted main SDP wherever the scan climbs above K_lo. Off:
    /// every main SDP waits until the scan has ended and is run only where it can be the answer
    /// (step 4, then step 5), so no main SDP is wasted; the same decisions and answer. A campaign
    /// (`isnc reproduce`, its runs in parallel on every core) pays CPU, not a slot's wall time:
    /// the closed loop turns it off.
    pub speculative_main: bool,
    /// Largest user subset whose phase one is tried before a schedule's own
    /// (`search`'s subset certificates; 0: none). A relaxation: an infeasible subset
    /// certifies the schedule infeasible, a feasible one says nothing.
    pub subset_certificates: usize,
}

impl Default for SdpSettings {
    fn default() -> Self {
        Self {
            formulation: Formulation::Reduced,
            solver: SdpSolver::NormalEquations,
            schedules: Schedules::Search,
            max_iter: 200,
            time_limit_s: f64::INFINITY,
            tol: 1e-8,
            parallel: true,
            mse_form: MseForm::Diagonal,
            leakage_form: LeakageForm::Schur,
            power_tiebreak: 1e-3,
            randomisations: 32,
            static_regularisation: 1e-8,
            retry_regularisation: 1e-7,
            subset_certificates: search::SUBSET_CERTIFICATES,
            speculative_main: true,
        }
    }
}

/// Whether the solver's status carries a solution to its accuracy.
pub fn usable(status: SolverStatus) -> bool {
    matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// One solve of an SDP (main SDP or phase one; every attempt of [`SdpSettings::solver`] and
/// its fallbacks).
#[derive(Debug, Clone, PartialEq)]
pub struct SolverRun {
    /// The last attempt's status (Clarabel's vocabulary).
    pub status: SolverStatus,
    /// The last attempt's solver (whose point it is).
    pub solver: SdpSolver,
    /// Interior-point iterations (over every attempt).
    pub iterations: u32,
    /// Wall time, setup included (s, over every attempt).
    pub seconds: f64,
    /// Attempts: 1, or more where the first ended without a usable status (the fallback to
    /// Clarabel, its retry at [`SdpSettings::retry_regularisation`]).
    pub attempts: u32,
    /// The optimal value: xi (W units of Tr C_e, main SDP) or the slack s (phase one).
    pub objective: f64,
    /// min over W of lambda_max / Tr W (1 = rank one) of the returned point.
    pub rank_one_ratio: f64,
    /// The relaxed covariances (before extraction) pass the verifier.
    pub relaxed_ok: bool,
    /// How far the returned point lies outside the cones of the conic form: the largest
    /// negative eigenvalue of its slack blocks, 0 inside (NaN where the form has a cone the
    /// normal-equation interior point does not take). Measured on `slot-seed1-index2`: the
    /// interior point's phase ones at K~ = 8..10 lie within 2e-11, Clarabel's
    /// (`AlmostSolved`) 6e-7, 8e-5 and 1.6e-3 outside, which is how its slacks differ.
    pub infeasibility: f64,
}

/// A schedule's verified allocation.
#[derive(Debug, Clone)]
pub struct SdpOutcome {
    /// Which path produced it.
    pub source: Source,
    /// The beams (indices of the original users).
    pub precoders: Precoders<f64>,
    /// The exact verifier's verdict (every constraint holds).
    pub verification: Verification,
    /// The predicted tracking MSE Tr C_e\[n\] of these beams (= `verification.mse`; the SDP's
    /// own optimum xi is [`SolverRun::objective`] of [`ScheduleResult::sdp`]).
    pub xi: f64,
    /// Obj(K~) of eq. ProblemFormulation with this MSE.
    pub objective: f64,
}

/// Why a schedule is infeasible: a certificate, never a solver failure.
#[derive(Debug, Clone, PartialEq)]
pub enum Infeasible {
    /// The SINR-only minimum power already exceeds p_max (lower bound `power`, W).
    SinrBound {
        /// A lower bound on the users' power (W).
        power: f64,
    },
    /// The phase-one SDP solved to a slack that is not negative (the constraints, relaxed by
    /// less than it, admit no point), to the solver's accuracy.
    PhaseOne {
        /// Optimal slack.
        slack: f64,
    },
    /// The phase one of a subset of the schedule's users (the newest user in correlation order
    /// and the `size - 1` others whose channels are most correlated with its) solved to a slack
    /// that is not negative: the subset admits no point, so neither does the schedule (dropping
    /// users keeps every constraint of the others, and each constraint's normalisation is its
    /// own user's, so the subset's slack is at most the schedule's).
    Subset {
        /// Users of the subset.
        size: usize,
        /// Optimal slack of the subset's phase one.
        slack: f64,
    },
    /// A smaller schedule is infeasible (feasibility is monotone: dropping a user keeps every
    /// constraint).
    Implied {
        /// The certified infeasible smaller K~.
        by: usize,
    },
}

/// Why a schedule was left undecided.
#[derive(Debug, Clone, PartialEq)]
pub enum Unknown {
    /// The phase-one SDP ended without a usable solution.
    PhaseOneFailed {
        /// Clarabel's status.
        status: SolverStatus,
    },
    /// Feasible by the phase one (or by a larger schedule's phase one), but no path produced a
    /// verified allocation.
    Unverified,
    /// Not examined (a search between certified bounds never reached it).
    NotExamined,
}

/// What was decided about one schedule.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// A verified allocation: [`ScheduleResult::answer`].
    Verified,
    /// Feasible (a larger schedule has a verified allocation, and dropping users keeps every
    /// constraint) and not solved: its objective bound cannot beat the answer.
    Dominated,
    /// Infeasible, with the certificate.
    Infeasible(Infeasible),
    /// Undecided.
    Unknown(Unknown),
}

impl Decision {
    /// A short name for reports.
    pub fn label(&self) -> &'static str {
        match self {
            Decision::Verified => "verified",
            Decision::Dominated => "dominated",
            Decision::Infeasible(Infeasible::SinrBound { .. }) => "infeasible-sinr-bound",
            Decision::Infeasible(Infeasible::PhaseOne { .. }) => "infeasible-phase-one",
            Decision::Infeasible(Infeasible::Subset { .. }) => "infeasible-subset",
            Decision::Infeasible(Infeasible::Implied { .. }) => "infeasible-implied",
            Decision::Unknown(Unknown::PhaseOneFailed { .. }) => "unknown-phase-one-failed",
            Decision::Unknown(Unknown::Unverified) => "unknown-unverified",
            Decision::Unknown(Unknown::NotExamined) => "unknown-not-examined",
        }
    }

    /// Undecided.
    pub fn unknown(&self) -> bool {
        matches!(self, Decision::Unknown(_))
    }
}

/// One candidate schedule of a slot.
#[derive(Debug, Clone)]
pub struct ScheduleResult {
    /// K~: the first K~ users in correlation order.
    pub k_tilde: usize,
    /// What was decided.
    pub decision: Decision,
    /// The phase ones of user subsets tried before the schedule's own, in order (the last one
    /// certified the schedule where the decision is [`Infeasible::Subset`]).
    pub subsets: Vec<SolverRun>,
    /// The phase-one SDP of the whole schedule, if it was run.
    pub phase_one: Option<SolverRun>,
    /// The main SDP, if it was run.
    pub sdp: Option<SolverRun>,
    /// Every path tried for the answer, in order, and whether its allocation verified.
    pub tried: Vec<(Source, bool)>,
    /// The verified allocation, if any.
    pub answer: Option<SdpOutcome>,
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
            .and_then(|s| s.answer.as_ref())
    }

    /// Schedules left undecided.
    pub fn unknown(&self) -> usize {
        self.schedules
            .iter()
            .filter(|s| s.decision.unknown())
            .count()
    }
}
