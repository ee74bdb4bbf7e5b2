//! Where the reference SDP serves more users than the core (issue 27; docs/design.md §4, "Why
//! the core served fewer users than the SDP"): how the SDP's AN differs from the core's. The
//! core's AN lies in the served users' null space, along v^ = (I - P_U) h^ / |(I - P_U) h^|,
//! and its masks along v^ too. Per slot of `isnc check allocation`'s source (ISNC, the first
//! SLOTS) where the SDP serves more than the core (`f32`, as on board), of the SDP's answer:
//!
//! * `an_user_share`: the share of its AN power in the served users' span, |P_U w_e|^2 / |w_e|^2,
//!   and `an_along_v`, |v^H w_e|^2 / |w_e|^2;
//! * `masks_along_v`: the served beams' null-space parts' alignment with v^ (mean of
//!   |v^H (I - P_U) w_k|^2 / |(I - P_U) w_k|^2);
//! * `max_isr`: the largest ratio over the served users of the AN's power to the signal's at
//!   the user (|h_k^H w_e|^2 / |h_k^H w_k|^2);
//! * `an_at_h_ratio`: the AN received at the predicted wiretap channel with z, the AN's
//!   user-space part, over without it (the null-space part rescaled to the same power);
//! * `leak`: the largest worst-case leakage rate over the served users, over the limit R_leak,
//!   of the answer as it is, without z, with only the part of z in the span of the
//!   zero-forcing directions c_k = U (U^H U)^{-1} e_k of the users that leak without z (c_k is
//!   heard by user k alone), and with only its part along P_U e (AN aimed at h^ through the
//!   users' span), each by the exact verifier.
//!
//! The last line: the slots where the SDP serves more, how many of them leak without z, the
//! range of that excess, and the largest excess left by each of the two parts of z alone.
//!
//! `cargo run --release -p isnc-host --example an_diag -- SCENARIO SEED SLOTS`.

use isnc_core::array::Steering;
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;
use isnc_host::reference::sdp::{solve_slot, SdpSettings};
use isnc_host::reference::verify::{verify, TOLERANCE};
use isnc_host::scenario::Scenario;
use isnc_host::sim::schemes::ISNC;
use isnc_host::sim::slots::paper_slots;
use nalgebra::{Complex, DMatrix};
use std::path::Path;

fn column(x: &Steering<f64>) -> DMatrix<Complex<f64>> {
    DMatrix::from_fn(16, 1, |r, _| x[r])
}

fn steering(x: &DMatrix<Complex<f64>>) -> Steering<f64> {
    Steering::from_fn(|r, _| x[(r, 0)])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: an_diag SCENARIO SEED SLOTS");
        std::process::exit(2);
    }
    let sc = Scenario::resolve(&args[1]).expect("scenario");
    let seed: u64 = args[2].parse().expect("SEED: an integer");
    let n: usize = args[3].parse().expect("SLOTS: an integer");
    let slots = paper_slots(&sc, n, seed, &ISNC).expect("slots");
    let (mut more, mut leak_without) = (0, 0);
    let mut gaps = Vec::new();
    for (i, s) in slots.iter().enumerate() {
        let problem = s.file.to_problem(Path::new("slot")).expect("problem");
        let core = isnc_core::allocation::allocate(&problem.cast::<f32>()).map_or(0, |a| a.served);
        let r = solve_slot(&problem, &SdpSettings::default()).expect("the reference SDP");
        let Some(o) = r.allocation() else { continue };
        let sdp = o.precoders.served_count();
        if sdp <= core {
            continue;
        }
        more += 1;
        let served: Vec<usize> = (0..K_MAX).filter(|&k| o.precoders.served[k]).collect();
        let u = DMatrix::from_fn(16, served.len(), |r, c| problem.h[served[c]][r]);
        let q = u.clone().qr().q();
        // (I - P_U) x.
        let null = |x: &Steering<f64>| x - steering(&(&q * (q.adjoint() * column(x))));
        let w_e = o.precoders.w_e;
        let w_null = null(&w_e);
        let z = w_e - w_null;
        let v = null(&problem.h_be);
        let v = v * Complex::new(1.0 / v.norm(), 0.0);
        let judge = |an: Steering<f64>| {
            let p = Precoders {
                w_e: an,
                ..o.precoders
            };
            verify(&problem, &p, TOLERANCE)
        };
        let worst = |users: &[isnc_host::reference::verify::UserCheck]| {
            users
                .iter()
                .map(|c| c.worst_leakage_rate / problem.params.r_leak)
                .fold(0.0, f64::max)
        };
        let as_is = judge(w_e);
        let rescaled = w_null * Complex::new(w_e.norm() / w_null.norm(), 0.0);
        let without = judge(rescaled);
        // The AN at the predicted wiretap channel, with z over without it.
        let at_e = problem.h_be.dotc(&w_e).norm_sqr() / problem.h_be.dotc(&rescaled).norm_sqr();
        // The part of z in the span of the leaking users' zero-forcing directions.
        let zf = &u
            * (u.adjoint() * &u)
                .try_inverse()
                .expect("the served users' Gram matrix");
        let leaking: Vec<usize> = (0..served.len())
            .filter(|&j| without.users[j].worst_leakage_rate > problem.params.r_leak)
            .collect();
        let c = DMatrix::from_fn(16, leaking.len(), |r, j| zf[(r, leaking[j])]);
        let z_c = (c.adjoint() * &c)
            .try_inverse()
            .map_or(Steering::zeros(), |g| {
                steering(&(&c * (g * (c.adjoint() * column(&z)))))
            });
        let with_c = judge(w_null + z_c);
        // Only the part of z along P_U e (AN aimed at the predicted wiretap channel through the
        // users' span).
        let e = problem.h_be * Complex::new(1.0 / problem.h_be.norm(), 0.0);
        let pue = e - null(&e);
        let z_e = pue * (pue.dotc(&z) / pue.norm_squared());
        let with_e = judge(w_null + z_e);
        let masks = served
            .iter()
            .map(|&k| {
                let m = null(&o.precoders.w[k]);
                if m.norm_squared() > 0.0 {
                    v.dotc(&m).norm_sqr() / m.norm_squared()
                } else {
                    1.0
                }
            })
            .sum::<f64>()
            / served.len() as f64;
        let max_isr = served
            .iter()
            .map(|&k| {
                let h = &problem.h[k];
                h.dotc(&w_e).norm_sqr() / h.dotc(&o.precoders.w[k]).norm_sqr()
            })
            .fold(0.0, f64::max);
        let leak_e = worst(&with_e.users);
        let leak = (
            worst(&as_is.users),
            worst(&without.users),
            worst(&with_c.users),
        );
        if leak.1 > 1.0 {
            leak_without += 1;
            gaps.push((leak.1 - 1.0, leak.2 - 1.0, leak_e - 1.0));
        }
        println!(
            "slot {i}: core {core} sdp {sdp} ({}) an_user_share {:.1e} an_along_v {:.4} \
             masks_along_v {masks:.4} max_isr {max_isr:.1e} an_at_h_ratio {at_e:.5} leak {:.4} / without z {:.4} / \
             with z along the leaking users' c_k ({} users, {:.2} of z's power) {:.4} / with z along \
             P_U e ({:.2} of z's power) {leak_e:.4}",
            o.source.label(),
            z.norm_squared() / w_e.norm_squared(),
            v.dotc(&w_e).norm_sqr() / w_e.norm_squared(),
            leak.0,
            leak.1,
            leaking.len(),
            z_c.norm_squared() / z.norm_squared().max(f64::MIN_POSITIVE),
            leak.2,
            z_e.norm_squared() / z.norm_squared().max(f64::MIN_POSITIVE),
        );
    }
    let (lo, hi) = gaps.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), g| {
        (lo.min(g.0), hi.max(g.0))
    });
    let left = |f: fn(&(f64, f64, f64)) -> f64| gaps.iter().map(f).fold(0.0f64, f64::max);
    println!(
        "slots={n} sdp_more={more} leak_without_z={leak_without} excess_without_z={lo:.4}..{hi:.4} \
         excess_with_zf_part_max={:.4} excess_with_pue_part_max={:.4}",
        left(|g| g.1),
        left(|g| g.2)
    );
}
