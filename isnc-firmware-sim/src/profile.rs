//! Where the instructions go: the building blocks of the stages, each metered once after the
//! recorded run, at the final slot's geometry (the on-board state after the last slot, predicted
//! one slot on, navigating from the last recorded own state). The update is metered on a
//! consistent echo (the measurement of the prediction plus 0.5 m along x) with 1 and with the
//! configured number of Gauss-Newton iterations. Inputs pass through `black_box`, so nothing is
//! folded at compile time.

use crate::meter::{span, Calibration};
use core::hint::black_box;
use isnc_core::allocation::{self, SlotProblem};
use isnc_core::array::steering;
use isnc_core::channel;
use isnc_core::nalgebra::{self, Matrix4, Vector6};
use isnc_core::recording::Replay;
use isnc_core::sensing;
use isnc_core::state::position;
use isnc_core::tracking::Tracker;

/// Number of kernels [`measure`] reports.
pub const KERNELS: usize = 19;

/// Meters the kernels; returns (name, instructions) for each. Not inlined, so its frame is not
/// part of the pipeline run's stack.
#[inline(never)]
pub fn measure(
    calibration: &Calibration,
    pipeline: &Replay<f32>,
) -> Result<[(&'static str, u64); KERNELS], isnc_core::Error> {
    let n = |t: u64| calibration.instructions(t);
    let params = *pipeline.onboard().params();
    let mut ob = *pipeline.onboard();
    let own_prev = *pipeline.own_prev();
    ob.predict();
    let (nav, navigate) = span(|| ob.navigate(black_box(&own_prev)));
    let nav = nav?;
    let own = nav.own();
    let x = *ob.tracker().predicted();
    let az = ob.tracker().config().azimuth;
    let dq = position(&x) - own.q;
    let phase = black_box(dq.x / dq.norm());

    let (_, sincos) = span(|| libm::sincosf(black_box(phase)));
    let (_, atan2) = span(|| libm::atan2f(black_box(dq.x), black_box(dq.y)));
    let (_, sqrt) = span(|| libm::sqrtf(black_box(dq.norm_squared())));
    let (_, steer) = span(|| steering(black_box(&dq)));
    let (wiretap, wt) = span(|| ob.wiretap(black_box(&own.q)));
    let wiretap = wiretap?;
    let (sigma, bound) = span(|| ob.bound(black_box(&own.q)));
    let sigma = sigma?;
    // Ten GUs on the ground around the I-UAV (distinct directions; co-located ones would
    // measure the degenerate-geometry error path).
    let users: [nalgebra::Vector3<f32>; 10] = core::array::from_fn(|k| {
        own.q + nalgebra::Vector3::new(30.0 + 15.0 * k as f32, 40.0 - 9.0 * k as f32, -75.0)
    });
    let (_, chans) = span(|| channel::user_channels(&params, black_box(&own.q), &users));
    let (posterior, info) = span(|| ob.information(black_box(&own)));
    let posterior = posterior?;
    let mut problem = SlotProblem::zeroed(params);
    let (built, prob) =
        span(|| ob.problem_into(black_box(&own), &wiretap, sigma, posterior, &mut problem));
    built?;
    let (alloc, allocate) = span(|| allocation::allocate(black_box(&problem)));
    let alloc = alloc?;
    let k = alloc.served;
    let (_, sched_k) = span(|| allocation::allocate_schedule(black_box(&problem), k));
    let (_, sched_0) = span(|| allocation::allocate_schedule(black_box(&problem), 0));
    let w_e = alloc.precoders.w_e;
    let (_, snr) = span(|| sensing::mf_snr(&params, black_box(&own.q), &position(&x), &w_e));
    let (_, lin) = span(|| sensing::linearize(az, black_box(&x), &own));
    let p = *ob.tracker().predicted_covariance();
    let (_, chol6) = span(|| black_box(p).cholesky());
    let s4: Matrix4<f32> = p.fixed_view::<4, 4>(0, 0).into_owned();
    let (_, chol4) = span(|| black_box(s4).cholesky());

    let truth = x + Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    let z = sensing::measure(az, &truth, &own)?;
    let tracker = *pipeline.onboard().tracker();
    let mut cfg = *tracker.config();
    cfg.iterations = 1;
    let mut plain = Tracker::new(
        cfg,
        tracker.slot_s(),
        *tracker.estimate(),
        *tracker.covariance(),
    )?;
    plain.predict();
    let mut iterated = *ob.tracker();
    let (r1, upd1) = span(|| plain.update(&params, Some(black_box(&z)), &own, &w_e));
    let (rn, updn) = span(|| iterated.update(&params, Some(black_box(&z)), &own, &w_e));
    r1?;
    rn?;
    Ok([
        ("libm sincosf", n(sincos)),
        ("libm atan2f", n(atan2)),
        ("libm sqrtf", n(sqrt)),
        ("steering vector (16)", n(steer)),
        ("navigate (L from the header)", n(navigate)),
        ("wiretap (channel + steering)", n(wt)),
        ("bound (int8 DNN)", n(bound)),
        ("user_channels (K = 10)", n(chans)),
        ("information (posterior information)", n(info)),
        ("problem_into (the slot problem: channels)", n(prob)),
        ("allocate (all schedules tried)", n(allocate)),
        ("allocate_schedule(K~ = chosen)", n(sched_k)),
        ("allocate_schedule(K~ = 0)", n(sched_0)),
        ("mf_snr (steering + gain)", n(snr)),
        ("linearize g, G", n(lin)),
        ("cholesky 6x6", n(chol6)),
        ("cholesky 4x4", n(chol4)),
        ("update, plain EKF (1 iteration)", n(upd1)),
        ("update, iterated as configured", n(updn)),
    ])
}
