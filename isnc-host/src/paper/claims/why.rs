//! The measured mechanism that breaks a claim ([`super::ClaimSpec`]'s `why`), one line with its
//! numbers, shown in summary.md for each claim that does not hold.

use super::{base, baselines, isnc, mean_of, nmse, rate};
use crate::paper::runs::{RunSet, Setting};
use crate::sim::metrics::RunSummary;
use crate::sim::schemes::WNS;

/// Mean of `f` over the seeds of `s`, as shown in a mechanism line.
fn shown_mean(set: &RunSet, s: Setting, f: impl Fn(&RunSummary) -> f64) -> String {
    format!("{:.2}", mean_of(set, s, f))
}

/// Claim 2: where the strict navigation problem has no solution.
pub(super) fn claim_2(set: &RunSet) -> String {
    let count = |l| {
        shown_mean(set, isnc(0.95, l, 0.0), |s| {
            s.invalid_nav_slots.len() as f64
        })
    };
    format!(
        "L = 1 has {} and L = 5 {} strictly infeasible slots per run: the E-UAV turns next to the \
         I-UAV and no acceleration within a_max keeps d_min to every predicted position (the best \
         of the six C4 half-spaces, exact for L = 1, finds none either); the fallback \
         (eq. NavProblemFormulationIII) flies those slots",
        count(1),
        count(5)
    )
}

/// Claim 5: which scheme is worst.
pub(super) fn claim_5(set: &RunSet) -> String {
    let (i0, _, w0, s0) = baselines();
    format!(
        "SCSS's time split (delta_Com = 0.7) costs it more rate ({} bit/s/Hz) than WNS's \
         hovering costs WNS ({}; NMSE {} vs ISNC's {}), and at omega = 1 ISNC with lambda = -0.95 \
         (the flight weighted away from the E-UAV) tracks worse than WNS (NMSE {} vs {})",
        shown_mean(set, s0, rate),
        shown_mean(set, w0, rate),
        shown_mean(set, w0, nmse),
        shown_mean(set, i0, nmse),
        shown_mean(set, isnc(-0.95, 5, 1.0), nmse),
        shown_mean(set, base(&WNS, 1.0), nmse),
    )
}

/// Claims 6 and 9's rate: how many users ISNC serves against the genie.
pub(super) fn served(set: &RunSet) -> String {
    let (i0, g0, _, _) = baselines();
    format!(
        "ISNC serves {} users per slot where GS serves {}, at the same rate per served user \
         ({} vs {} bit/s/Hz): its precoders must keep the leakage below r_leak over the whole \
         ball ||dh_be||^2 <= sigma_h^2, whose 0.999 coverage in every band makes it many times \
         the actual error (bound_over_error in reproduce's last line); GS knows h_be",
        shown_mean(set, i0, |s| s.mean_served),
        shown_mean(set, g0, |s| s.mean_served),
        shown_mean(set, i0, RunSummary::rate_per_served),
        shown_mean(set, g0, RunSummary::rate_per_served),
    )
}

/// Claim 9: the rate (as claim 6) and the NMSE, carried by the track's first slots.
pub(super) fn claim_9(set: &RunSet) -> String {
    let (i0, _, _, _) = baselines();
    // The NMSE of ISNC's slots before and from [`NMSE_SETTLED`], pooled over the seeds.
    let (mut early, mut late) = (Vec::new(), Vec::new());
    for r in set.seeds(i0).values() {
        for s in &r.slots {
            if s.n < NMSE_SETTLED {
                &mut early
            } else {
                &mut late
            }
            .push(s.nmse_lin);
        }
    }
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let split = if early.is_empty() || late.is_empty() {
        String::new()
    } else {
        format!(
            " ({:.2} over slots 1..{NMSE_SETTLED}: the initial error ([eve] initial_sd) and the far \
             approach; {:.3} from slot {NMSE_SETTLED} on)",
            avg(&early),
            avg(&late)
        )
    };
    format!(
        "{}; the NMSE {} is the mean of the filter's tr C / MSE_max over every slot{split}",
        served(set),
        shown_mean(set, i0, nmse),
    )
}

/// The slot from which claim 9's mechanism counts the track as settled.
const NMSE_SETTLED: usize = 50;
