//! Cross-checks of the on-board allocator against the host's exact verifier.

use isnc_core::allocation::{allocate, worst_case_leakage, LEAKAGE_ROUNDING};
use isnc_core::array::Steering;
use isnc_host::reference::verify::{outer, verify, worst_case_quadratic, TOLERANCE};
use isnc_host::scenario::Scenario;
use isnc_host::sim::schemes::{ISNC, ISNC_SET};
use isnc_host::sim::slots::paper_slots;
use nalgebra::Complex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

#[test]
fn core_allocations_pass_the_exact_verifier_in_f32_and_f64() {
    let s = Scenario::preset("paper").unwrap();
    let slots = paper_slots(&s, 96, 7, &ISNC).unwrap();
    let (mut served32, mut served64) = (0, 0);
    let (mut hopeless, mut easy) = (0, 0);
    for (i, slot) in slots.iter().enumerate() {
        let p = slot.file.to_problem(Path::new("t")).unwrap();
        let a64 = allocate(&p).unwrap();
        let v = verify(&p, &a64.precoders, TOLERANCE);
        assert!(v.ok(), "slot {i} f64: {:?}", v.violations());
        assert!(
            (v.mse / a64.mse - 1.0).abs() < 1e-6,
            "slot {i}: verifier mse {} core mse {}",
            v.mse,
            a64.mse
        );
        let a32 = allocate(&p.cast::<f32>()).unwrap();
        let v = verify(&p, &a32.precoders.cast(), TOLERANCE);
        assert!(v.ok(), "slot {i} f32: {:?}", v.violations());
        served64 += a64.served;
        served32 += a32.served;
        hopeless += usize::from(a64.served <= 1);
        easy += usize::from(a64.served >= 9);
    }
    // The sweep includes hopeless slots (few served) and easy ones (nine or ten).
    // (Since the bound input dominates the full covariance, 50 of the 96 closed-loop slots serve
    // at most one user and 3 nine or ten, 253 served in all: the test asked for more than 3 per
    // slot before, a mix it no longer has.)
    assert!(
        hopeless > 0 && easy > 0,
        "{hopeless} hopeless, {easy} easy slots"
    );
    assert!(served64 > 96 && served64 < 10 * 96, "{served64}");
    assert!(
        (served32 as i64 - served64 as i64).abs() <= 4,
        "{served32} vs {served64}"
    );
}

fn random_vec(rng: &mut ChaCha8Rng, s: f64) -> Steering<f64> {
    Steering::from_fn(|_, _| Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * s)
}

#[test]
fn core_leakage_bound_matches_the_exact_trust_region_maximum() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for case in 0..200 {
        let h = random_vec(&mut rng, 0.25);
        let w = random_vec(&mut rng, 0.02);
        // A third nearly parallel beams.
        let v = match case % 3 {
            0 => w * Complex::new(3.0, 0.5) + random_vec(&mut rng, 1e-4),
            _ => random_vec(&mut rng, 0.3),
        };
        let sigma = [0.0, 0.01, 0.3, 1.0, 3.0][case % 5] * h.norm();
        let gamma = 0.0069;
        let core = worst_case_leakage(&h, sigma, &w, &v, gamma);
        let a = outer(&w) - outer(&v) * Complex::new(gamma, 0.0);
        let exact = worst_case_quadratic(&a, &h, sigma);
        assert!(
            core.value >= exact.lower - 1e-9 * core.scale,
            "case {case}: core {} < exact {}",
            core.value,
            exact.lower
        );
        assert!(
            core.value <= exact.upper + 1e-6 * core.scale,
            "case {case}: core {} >> exact {}",
            core.value,
            exact.upper
        );
        // f32: still an upper bound once the rounding allowance is added.
        let c = |x: &Steering<f64>| x.map(|z| Complex::new(z.re as f32, z.im as f32));
        let b32 = worst_case_leakage(&c(&h), sigma as f32, &c(&w), &c(&v), gamma as f32);
        let allowance = LEAKAGE_ROUNDING * b32.scale as f64;
        assert!(
            b32.value as f64 + allowance >= exact.lower,
            "case {case}: f32 {} vs {}",
            b32.value,
            exact.lower
        );
    }
}

// ---------------------------------------------------------------------------------------------
// The reference SDP (isnc_host::reference::sdp), on slots kept as fixtures (`isnc slot dump`).

use isnc_core::allocation::{allocate_schedule, SlotProblem};
use isnc_host::precision::Precision;
use isnc_host::reference::comparison::compare;
use isnc_host::reference::sdp::{
    diagonal_information, phase_one, phase_one_of, sinr_power_bound, solve_schedule, solve_slot,
    subset_users, usable, Decision, Formulation, Infeasible, LeakageForm, MseForm, Schedules,
    SdpSettings, SdpSolver, Source, PHASE_ONE_FEASIBLE,
};
use isnc_host::reference::slot_file::SlotFile;

fn fixture(name: &str) -> SlotProblem<f64> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    SlotFile::load(&path).unwrap().to_problem(&path).unwrap()
}

/// `isnc slot dump --seed 1 --index 2`: the core serves 8 users; the SDP's extracted beams at
/// K~ = 8 fail the verifier (the reference used to return 7). `--index 1`: the phase one says
/// K~ = 7 is feasible, its extraction (rank-one ratio 0.993) fails (the reference used to return
/// 6). The recovery must find verified allocations of 8 and 7 users. Both failures are of
/// Clarabel's points (which the recovery was built on and which is kept as the fallback); the
/// normal-equation interior point's extraction may verify at once, and must reach the same
/// schedules.
#[test]
fn recovery_keeps_the_feasible_schedules_of_the_two_named_slots() {
    let cases = [("slot-seed1-index2.json", 8), ("slot-seed1-index1.json", 7)];
    for (solver, (file, k)) in [SdpSolver::Clarabel, SdpSolver::NormalEquations]
        .into_iter()
        .flat_map(|s| cases.map(|c| (s, c)))
    {
        let st = SdpSettings {
            solver,
            ..SdpSettings::default()
        };
        let name = format!("{file} ({solver:?})");
        let p = fixture(file);
        let r = solve_slot(&p, &st).unwrap();
        let a = r.allocation().expect("an answer");
        assert_eq!(r.best, Some(k), "{name}");
        assert_eq!(a.precoders.served_count(), k, "{name}");
        // Independently verified: power, every rate >= R_min, every worst-case leakage.
        let v = verify(&p, &a.precoders, TOLERANCE);
        assert!(v.ok(), "{name}: {:?}", v.violations());
        assert!(
            v.power <= p.params.p_max * (1.0 + 1e-6),
            "{name}: {}",
            v.power
        );
        for u in &v.users {
            assert!(u.rate >= p.params.r_min * (1.0 - 1e-6), "{name}: {u:?}");
            assert!(
                u.worst_leakage_rate <= p.params.r_leak * (1.0 + 1e-4),
                "{name}: {u:?}"
            );
        }
        let s = &r.schedules[k];
        assert_eq!(s.decision, Decision::Verified);
        if solver == SdpSolver::Clarabel {
            // The extracted beams of K~ failed: another path produced the answer.
            assert_eq!(s.tried.first(), Some(&(Source::Extracted, false)), "{name}");
            assert_ne!(a.source, Source::Extracted);
        }
        // Never worse than the core's design of the same schedule.
        if let Some(core) = allocate_schedule(&p, k).unwrap() {
            assert!(
                a.xi <= core.mse * (1.0 + 1e-9),
                "{name}: {} vs {}",
                a.xi,
                core.mse
            );
        }
        // Every larger schedule is certified infeasible, none is left undecided.
        assert_eq!(r.unknown(), 0, "{name}");
        for s in &r.schedules[k + 1..] {
            assert!(
                matches!(s.decision, Decision::Infeasible(_)),
                "{name}: {s:?}"
            );
        }
    }
}

#[test]
fn reduced_equals_full_on_small_schedules() {
    let p = fixture("slot-seed11-index9.json");
    let reduced = SdpSettings::default();
    let full = SdpSettings {
        formulation: Formulation::Full,
        ..reduced
    };
    for k in 1..=2 {
        let a = solve_schedule(&p, k, &reduced).unwrap();
        let b = solve_schedule(&p, k, &full).unwrap();
        assert!(usable(a.sdp.status) && usable(b.sdp.status), "{a:?} {b:?}");
        let rel = (a.sdp.objective - b.sdp.objective).abs() / b.sdp.objective;
        assert!(
            rel <= 1e-6,
            "K~ = {k}: reduced {} full {}",
            a.sdp.objective,
            b.sdp.objective
        );
        let (va, vb) = (a.answer.unwrap(), b.answer.unwrap());
        // The extracted beams verify (the repair may then beat them: AN up to the budget).
        assert_eq!(a.tried.first(), Some(&(Source::Extracted, true)));
        assert!(va.xi <= a.sdp.objective * (1.0 + 1e-5));
        assert!((va.xi / vb.xi - 1.0).abs() < 1e-5, "{} {}", va.xi, vb.xi);
        // Near rank one (measured at K~ = 1: 0.9968 with LeakageForm::Schur, 0.9996 with the
        // printed LMI; the interior point stops at another point of the optimal face).
        assert!(a.sdp.rank_one_ratio > 0.99, "{}", a.sdp.rank_one_ratio);
    }
}

#[test]
fn printed_c4b_agrees_with_the_diagonal_form() {
    let p = fixture("slot-seed11-index9.json");
    let diag = SdpSettings::default();
    let paper = SdpSettings {
        mse_form: MseForm::PaperLmi,
        ..diag
    };
    for k in 0..=2 {
        let a = solve_schedule(&p, k, &diag).unwrap().answer.unwrap();
        let b = solve_schedule(&p, k, &paper).unwrap().answer.unwrap();
        let rel = (a.xi - b.xi).abs() / a.xi;
        assert!(rel < 1e-4, "K~ = {k}: {} vs {}", a.xi, b.xi);
    }
    let (c, l) = diagonal_information(&p.info.prior_information().unwrap(), &p.info.per_gain);
    for g in [0.0, 0.3, 7.0] {
        let direct = p.info.mse(g).unwrap();
        let diag: f64 = (0..6).map(|j| c[j] / (1.0 + g * l[j])).sum();
        assert!((direct / diag - 1.0).abs() < 1e-7, "{direct} vs {diag}");
    }
}

/// The Schur complement form of C3bar (r x r LMI and a rotated SOC, the default) is exactly
/// the printed (r + 1) x (r + 1) LMI: the same verified MSE to the solver's accuracy and the same
/// phase-one verdicts (the slacks differ: another normalisation of the relaxation).
#[test]
fn schur_leakage_form_agrees_with_the_printed_lmi() {
    let p = fixture("slot-seed1-index2.json");
    let schur = SdpSettings::default();
    assert_eq!(schur.leakage_form, LeakageForm::Schur);
    let printed = SdpSettings {
        leakage_form: LeakageForm::Printed,
        ..schur
    };
    for k in [1, 4, 8] {
        let a = solve_schedule(&p, k, &schur).unwrap();
        let b = solve_schedule(&p, k, &printed).unwrap();
        assert!(usable(a.sdp.status) && usable(b.sdp.status), "{a:?} {b:?}");
        let rel = (a.sdp.objective - b.sdp.objective).abs() / b.sdp.objective;
        assert!(
            rel < 1e-4,
            "K~ = {k}: SDP {} vs {}",
            a.sdp.objective,
            b.sdp.objective
        );
        let (va, vb) = (a.answer.unwrap(), b.answer.unwrap());
        assert!(va.verification.ok() && vb.verification.ok());
        assert!(
            (va.xi / vb.xi - 1.0).abs() < 1e-4,
            "K~ = {k}: {} vs {}",
            va.xi,
            vb.xi
        );
    }
    for k in [8, 9] {
        let (sa, a) = phase_one(&p, k, &schur)
            .map(|r| (r.status, r.objective))
            .unwrap();
        let (sb, b) = phase_one(&p, k, &printed)
            .map(|r| (r.status, r.objective))
            .unwrap();
        assert!(usable(sa) && usable(sb), "{sa:?} {sb:?}");
        assert_eq!(
            a < PHASE_ONE_FEASIBLE,
            b < PHASE_ONE_FEASIBLE,
            "K~ = {k}: slack {a} vs {b}"
        );
    }
}

#[test]
fn every_schedule_and_the_search_agree_on_a_small_slot() {
    let p = fixture("slot-seed11-index9.json");
    let search = solve_slot(&p, &SdpSettings::default()).unwrap();
    let all = solve_slot(
        &p,
        &SdpSettings {
            schedules: Schedules::All,
            ..SdpSettings::default()
        },
    )
    .unwrap();
    assert_eq!(search.best, all.best);
    let k = search.best.unwrap();
    assert!(k >= 2, "{k}");
    let (a, b) = (search.allocation().unwrap(), all.allocation().unwrap());
    assert!((a.xi / b.xi - 1.0).abs() < 1e-9, "{} {}", a.xi, b.xi);
    // All: every schedule up to K~* solved and verified; Search: the smaller ones dominated.
    for s in &all.schedules[..k] {
        assert_eq!(s.decision, Decision::Verified, "{s:?}");
    }
    for s in &search.schedules[..k] {
        assert!(
            s.decision == Decision::Dominated || s.decision == Decision::Verified,
            "{s:?}"
        );
    }
    assert_eq!(search.unknown(), 0);
}

/// Without the speculative main SDP of the lower bound (the closed loop's setting), a slot where
/// the scan climbs above the core's schedule gets the same answer from fewer main SDPs: K_lo is
/// dominated instead of solved.
#[test]
fn no_speculative_main_gives_the_same_answer_with_fewer_solves() {
    // The core serves 6, the reference 7.
    let p = fixture("slot-seed1-index1.json");
    let on = solve_slot(&p, &SdpSettings::default()).unwrap();
    let off = solve_slot(
        &p,
        &SdpSettings {
            speculative_main: false,
            ..SdpSettings::default()
        },
    )
    .unwrap();
    assert_eq!(on.best, off.best);
    let (a, b) = (on.allocation().unwrap(), off.allocation().unwrap());
    assert_eq!(a.source, b.source);
    assert!((a.xi / b.xi - 1.0).abs() < 1e-12, "{} {}", a.xi, b.xi);
    let mains = |s: &isnc_host::reference::sdp::SlotResult| {
        s.schedules.iter().filter(|r| r.sdp.is_some()).count()
    };
    assert!(mains(&off) < mains(&on), "{} {}", mains(&off), mains(&on));
    for (x, y) in on.schedules.iter().zip(&off.schedules) {
        if x.decision != y.decision {
            assert_eq!(x.decision, Decision::Verified, "{x:?}");
            assert_eq!(y.decision, Decision::Dominated, "{y:?}");
        }
    }
    assert_eq!(off.unknown(), 0);
}

/// The normal-equation interior point (the default) and Clarabel solve the same SDPs: on the
/// named slot, main SDPs at K~ = 1, 4 (dense normal equations) and 8 (752 variables: sparse,
/// the C2 rows as a low-rank term) run without a fallback to Clarabel, their relaxed points and
/// answers verify, xi agrees to 1e-5 relative where Clarabel's relaxed point verifies too (1e-4
/// where it does not), and the phase ones of K~ = 8..10 agree in the verdict and in the slack
/// within Clarabel's own accuracy, ours inside the cones.
#[test]
fn the_normal_equation_interior_point_agrees_with_clarabel() {
    let p = fixture("slot-seed1-index2.json");
    let ne = SdpSettings::default();
    assert_eq!(ne.solver, SdpSolver::NormalEquations);
    let cl = SdpSettings {
        solver: SdpSolver::Clarabel,
        ..ne
    };
    for k in [1, 4, 8] {
        let a = solve_schedule(&p, k, &ne).unwrap();
        let b = solve_schedule(&p, k, &cl).unwrap();
        assert_eq!(a.sdp.solver, SdpSolver::NormalEquations, "K~ = {k}: {a:?}");
        assert_eq!(b.sdp.solver, SdpSolver::Clarabel);
        assert!(usable(a.sdp.status) && usable(b.sdp.status), "{a:?} {b:?}");
        assert!(a.sdp.relaxed_ok, "K~ = {k}: {a:?}");
        // Clarabel's point is the reference where it verifies (K~ = 1, 4); at K~ = 8 it stops
        // AlmostSolved at a point that fails the verifier, 1.7e-5 below ours.
        let within = if b.sdp.relaxed_ok { 1e-5 } else { 1e-4 };
        let rel = (a.sdp.objective - b.sdp.objective).abs() / b.sdp.objective;
        assert!(
            rel <= within,
            "K~ = {k}: xi {} vs Clarabel {}",
            a.sdp.objective,
            b.sdp.objective
        );
        assert_eq!(b.sdp.relaxed_ok, k != 8, "K~ = {k}: {b:?}");
        let (va, vb) = (a.answer.unwrap(), b.answer.unwrap());
        assert!(va.verification.ok() && vb.verification.ok());
        assert!((va.xi / vb.xi - 1.0).abs() < 1e-4, "{} {}", va.xi, vb.xi);
    }
    for k in 8..=10 {
        let a = phase_one(&p, k, &ne).unwrap();
        let b = phase_one(&p, k, &cl).unwrap();
        assert!(usable(a.status) && usable(b.status), "{a:?} {b:?}");
        assert_eq!(a.solver, SdpSolver::NormalEquations, "K~ = {k}: {a:?}");
        let feasible = |r: &isnc_host::reference::sdp::SolverRun| r.objective < PHASE_ONE_FEASIBLE;
        assert_eq!(feasible(&a), feasible(&b), "K~ = {k}");
        // Ours is inside the cones; Clarabel's AlmostSolved points (gap up to its reduced
        // 5e-5) lie outside them by 6e-7, 8e-5 and 1.6e-3, which moves their slacks. The two
        // agree within that, and where Clarabel's point is (nearly) inside, ours is no worse.
        assert!(a.infeasibility < 1e-9, "K~ = {k}: {a:?}");
        assert!(
            (a.objective - b.objective).abs()
                <= 5e-5 * (1.0 + b.objective.abs()) + 2.0 * b.infeasibility,
            "K~ = {k}: slack {} vs {} ({b:?})",
            a.objective,
            b.objective
        );
        if b.infeasibility < 1e-6 {
            assert!(a.objective <= b.objective + 1e-9, "K~ = {k}: {a:?} {b:?}");
        }
    }
}

/// sigma_h^2 = 0 (GS): C3bar is the nominal leakage row (the S-procedure LMI has no attained
/// optimum there). It solves without a fallback, verifies, and is the limit of the robust form:
/// at sigma_h^2 = 1e-6 |h^_be|^2 the robust xi and phase-one slack are no smaller and close.
#[test]
fn a_known_wiretap_channel_takes_the_nominal_leakage_row() {
    let mut p = fixture("slot-seed1-index2.json");
    let st = SdpSettings::default();
    p.sigma_h2 = 0.0;
    let nominal = solve_schedule(&p, 6, &st).unwrap();
    let (s_nominal, slack_nominal) = phase_one(&p, 8, &st)
        .map(|r| (r.status, r.objective))
        .unwrap();
    p.sigma_h2 = 1e-6 * p.h_be.norm_squared();
    let robust = solve_schedule(&p, 6, &st).unwrap();
    let (s_robust, slack_robust) = phase_one(&p, 8, &st)
        .map(|r| (r.status, r.objective))
        .unwrap();
    for s in [&nominal, &robust] {
        assert!(usable(s.sdp.status), "{s:?}");
        assert_eq!(s.sdp.solver, SdpSolver::NormalEquations, "{s:?}");
        assert!(s.answer.as_ref().is_some_and(|a| a.verification.ok()));
    }
    assert!(usable(s_nominal) && usable(s_robust));
    let (a, b) = (nominal.sdp.objective, robust.sdp.objective);
    assert!(
        a <= b * (1.0 + 1e-5) && b <= a * 1.01,
        "xi nominal {a}, robust {b}"
    );
    assert!(
        slack_nominal <= slack_robust + 1e-6 && slack_robust - slack_nominal < 1e-2,
        "slack nominal {slack_nominal}, robust {slack_robust}"
    );
}

#[test]
fn phase_one_and_sinr_bound_decide_feasibility() {
    let p = fixture("slot-seed11-index9.json");
    let st = SdpSettings::default();
    let (status, slack) = phase_one(&p, 2, &st)
        .map(|r| (r.status, r.objective))
        .unwrap();
    assert!(usable(status));
    assert!(slack < 0.0, "{slack}");
    // A budget of 1e-6 W cannot serve anyone: the SINR bound and the phase one both say so.
    let mut q = p;
    q.params.p_max = 1e-6;
    let order = q.correlation_order();
    let bound = sinr_power_bound(&q, &order[..2], q.params.p_max);
    assert!(bound > q.params.p_max);
    let (status, slack) = phase_one(&q, 2, &st)
        .map(|r| (r.status, r.objective))
        .unwrap();
    assert!(usable(status));
    assert!(slack > 0.0, "{slack}");
    let r = solve_slot(&q, &st).unwrap();
    assert_eq!(r.best, Some(0));
    assert!(matches!(
        r.schedules[1].decision,
        Decision::Infeasible(Infeasible::SinrBound { .. })
    ));
    // The SINR-only bound never exceeds the power the core's design needs.
    let core = allocate_schedule(&p, 2).unwrap().unwrap();
    let user_power: f64 = (0..10)
        .filter(|&k| core.precoders.served[k])
        .map(|k| core.precoders.w[k].norm_squared())
        .sum();
    assert!(sinr_power_bound(&p, &order[..2], f64::INFINITY) <= user_power);
}

/// The invariant of `isnc check allocation` on a few of its slots (the command checks it on
/// all of them): the reference serves at least as many users as the core, at equal counts with
/// an MSE no larger (within the margin), and every answer verifies.
#[test]
fn reference_is_never_below_the_core_on_check_slots() {
    let s = Scenario::preset("paper").unwrap();
    let slots = paper_slots(&s, 6, 11, &ISNC).unwrap();
    for (i, slot) in slots.iter().enumerate() {
        let c = compare(&slot.file, "t", &SdpSettings::default(), Precision::F32).unwrap();
        assert!(c.core_ok && c.sdp_ok, "slot {i}: {c:?}");
        assert!(!c.below_core(), "slot {i}: {c:?}");
        assert_eq!(c.unknown, 0, "slot {i}: {c:?}");
    }
}

/// `isnc slot dump --seed 11 --index 27`: the core serves 5; the phase one of K~ = 6 ends in
/// Clarabel's `NumericalError` at its default regularisation (it left the schedule undecided).
/// Without the retry, a failed run decides nothing (never "infeasible", and the scan goes on);
/// with it, every schedule is decided and the answer serves 5.
#[test]
fn a_failed_phase_one_is_unknown_and_its_retry_decides_it() {
    let p = fixture("slot-seed11-index27.json");
    // The schedules' own phase ones: a subset certificate would spare the one that fails.
    // Clarabel alone: its failures and its retry (the normal-equation interior point solves
    // them all; its failures would go to Clarabel, `sdp_by_clarabel` of `check allocation`).
    let st = SdpSettings {
        subset_certificates: 0,
        solver: SdpSolver::Clarabel,
        ..SdpSettings::default()
    };
    let no_retry = SdpSettings {
        retry_regularisation: st.static_regularisation,
        ..st
    };
    let r = solve_slot(&p, &no_retry).unwrap();
    let mut failed = 0;
    for (k, s) in r.schedules.iter().enumerate() {
        let Some(run) = &s.phase_one else { continue };
        assert_eq!(run.attempts, 1);
        if !usable(run.status) {
            failed += 1;
            assert!(
                matches!(s.decision, Decision::Unknown(_)),
                "K~ = {k}: {:?}",
                s.decision
            );
            // The scan went on above it.
            let next = &r.schedules[k + 1];
            assert!(next.phase_one.is_some() || matches!(next.decision, Decision::Infeasible(_)));
        }
    }
    let r = solve_slot(&p, &st).unwrap();
    assert_eq!(r.unknown(), 0, "{:?}", r.schedules);
    let k = r.best.unwrap();
    assert!(k >= 5, "{k}");
    let a = r.allocation().unwrap();
    assert!(verify(&p, &a.precoders, TOLERANCE).ok());
    let retried = r
        .schedules
        .iter()
        .filter_map(|s| s.phase_one.as_ref())
        .filter(|run| run.attempts == 2)
        .count();
    // Where the first run failed, the retry ran (and decided: unknown == 0 above).
    assert!(retried >= failed, "{retried} retries, {failed} failures");
    for s in &r.schedules[k + 1..] {
        assert!(matches!(s.decision, Decision::Infeasible(_)), "{s:?}");
    }
}

/// A subset's phase one is a relaxation of its schedule's: where a subset is infeasible, so is
/// the whole schedule, with a slack at least the subset's. On the two named slots (the
/// reference serves 8 and 7 of 10): K~ = 8 and 9, subsets of up to 5 users.
#[test]
fn an_infeasible_subset_certifies_its_schedule() {
    let st = SdpSettings::default();
    let mut certified = 0;
    for name in ["slot-seed1-index2.json", "slot-seed1-index1.json"] {
        let p = fixture(name);
        let order = p.correlation_order();
        for k in 8..=9 {
            let users = &order[..k];
            let (status, full) = phase_one(&p, k, &st)
                .map(|r| (r.status, r.objective))
                .unwrap();
            assert!(usable(status), "{name} K~ = {k}: {status:?}");
            for size in 1..=5 {
                let subset = subset_users(&p, users, size);
                assert_eq!(subset.len(), size);
                assert_eq!(subset[0], order[k - 1], "the newest user first");
                assert!(subset.iter().all(|u| users.contains(u)));
                let (status, slack) = phase_one_of(&p, &subset, &st)
                    .map(|r| (r.status, r.objective))
                    .unwrap();
                if usable(status) && slack >= PHASE_ONE_FEASIBLE {
                    certified += 1;
                    assert!(full >= PHASE_ONE_FEASIBLE, "{name} K~ = {k}: {full}");
                    assert!(full >= slack - 1e-5, "{name} K~ = {k}: {full} < {slack}");
                }
            }
        }
    }
    assert!(
        certified > 0,
        "no subset was infeasible: the test tested nothing"
    );
}

/// The subset certificates change the cost of a slot, not its answer: the same schedules
/// decided feasible and infeasible, the same K~ and MSE as with the schedules' own phase ones.
#[test]
fn subset_certificates_decide_as_the_full_phase_ones() {
    let with = SdpSettings::default();
    let without = SdpSettings {
        subset_certificates: 0,
        ..with
    };
    let mut by_subset = 0;
    for name in ["slot-seed1-index2.json", "slot-seed1-index1.json"] {
        let p = fixture(name);
        let a = solve_slot(&p, &with).unwrap();
        let b = solve_slot(&p, &without).unwrap();
        assert_eq!(a.best, b.best, "{name}");
        assert_eq!(a.unknown(), 0, "{name}");
        let (x, y) = (a.allocation().unwrap(), b.allocation().unwrap());
        assert!(
            (x.xi / y.xi - 1.0).abs() < 1e-9,
            "{name}: {} {}",
            x.xi,
            y.xi
        );
        for (s, t) in a.schedules.iter().zip(&b.schedules) {
            let infeasible = |d: &Decision| matches!(d, Decision::Infeasible(_));
            assert_eq!(
                infeasible(&s.decision),
                infeasible(&t.decision),
                "{name}: {s:?} {t:?}"
            );
            if matches!(s.decision, Decision::Infeasible(Infeasible::Subset { .. })) {
                by_subset += 1;
                assert!(s.phase_one.is_none() && !s.subsets.is_empty(), "{s:?}");
            }
        }
    }
    assert!(by_subset > 0, "no schedule was certified by a subset");
}

/// The verifier's cheap decision (no reported leakage rates) is its full verdict.
#[test]
fn holds_is_the_verdict_of_verify() {
    for name in ["slot-seed1-index1.json", "slot-seed1-index2.json"] {
        let p = fixture(name);
        for k in 0..=8 {
            let Some(a) = allocate_schedule(&p, k).unwrap() else {
                continue;
            };
            let mut pre = a.precoders;
            assert!(verify(&p, &pre, TOLERANCE).ok());
            assert!(isnc_host::reference::verify::holds(&p, &pre, TOLERANCE));
            // Each constraint broken in turn: power (AN x 2), SINR (user power / 2), leakage
            // (AN removed).
            for case in 0..3 {
                let mut q = pre;
                match case {
                    0 => q.w_e *= Complex::new(2.0, 0.0),
                    1 if k > 0 => {
                        let u = (0..10).find(|&u| q.served[u]).unwrap();
                        q.w[u] *= Complex::new(0.5f64.sqrt(), 0.0);
                    }
                    2 if k > 0 => q.w_e = Steering::zeros(),
                    _ => continue,
                }
                let v = verify(&p, &q, TOLERANCE);
                assert_eq!(
                    v.ok(),
                    isnc_host::reference::verify::holds(&p, &q, TOLERANCE),
                    "{name} K~ = {k} case {case}"
                );
            }
            pre.served = [false; 10];
            assert!(isnc_host::reference::verify::holds(&p, &pre, TOLERANCE));
        }
    }
}

/// ISNC-E's problems carry the covariance's set: the reference SDP over it (C3 as the set's
/// S-procedure LMI) on its closed-loop slots. On every slot its answer verifies over the set and
/// serves no fewer than the core; at the answer's schedule the normal-equation interior point,
/// Clarabel, and the full 16-antenna formulation (another basis, so another N and another
/// residual block) reach the same optimum xi. At least 10 slots with a schedule (10 of the 14;
/// measured: the SDP serves more than the core on 4 of them, 7/6, 4/2, 9/4, 8/3).
#[test]
fn the_sdp_over_the_set_agrees_with_clarabel_and_the_full_formulation() {
    let s = Scenario::preset("paper").unwrap();
    let ne = SdpSettings::default();
    let cl = SdpSettings {
        solver: SdpSolver::Clarabel,
        ..ne
    };
    let full = SdpSettings {
        formulation: Formulation::Full,
        ..ne
    };
    let mut compared = 0;
    for (i, slot) in paper_slots(&s, 14, 11, &ISNC_SET)
        .unwrap()
        .iter()
        .enumerate()
    {
        let p = slot.file.to_problem(Path::new("slot")).unwrap();
        assert!(p.set.is_some(), "slot {i} has no set");
        let c = compare(&slot.file, "t", &ne, Precision::F32).unwrap();
        assert!(c.core_ok && c.sdp_ok, "slot {i}: {c:?}");
        assert!(!c.below_core(), "slot {i}: {c:?}");
        assert_eq!(c.unknown, 0, "slot {i}: {c:?}");
        let k = c.sdp_k;
        if k == 0 {
            continue;
        }
        let a = solve_schedule(&p, k, &ne).unwrap();
        let b = solve_schedule(&p, k, &cl).unwrap();
        let f = solve_schedule(&p, k, &full).unwrap();
        // Ours is no worse than either (1e-5); Clarabel may stop above it at its reduced
        // tolerances (`AlmostSolved`, gap 5e-5): 1e-4 there (measured: 8.5e-5 at K~ = 10 on
        // slot 13, a point that verifies; every other pair within 1.3e-6).
        for (name, o, above) in [("clarabel", &b, 1e-4), ("full", &f, 1e-5)] {
            assert!(usable(o.sdp.status), "slot {i} K~ = {k} {name}: {o:?}");
            let (xi, other) = (a.sdp.objective, o.sdp.objective);
            assert!(
                xi <= other * (1.0 + 1e-5) && other <= xi * (1.0 + above),
                "slot {i} K~ = {k}: xi {xi} vs {name} {other}"
            );
        }
        assert!(a.answer.unwrap().verification.ok(), "slot {i}");
        compared += 1;
    }
    assert!(compared >= 10, "{compared} slots with a schedule");
}
