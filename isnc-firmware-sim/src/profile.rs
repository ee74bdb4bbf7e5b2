//! Where the instructions go: the building blocks of the stages, each metered once after the
//! recorded run, at the final slot's geometry (the last own state and the tracker's last
//! posterior, predicted one slot on). The update is metered on a consistent echo (the measurement
//! of the prediction plus 0.5 m along x) with 1 and with the configured number of Gauss-Newton
//! iterations. Inputs pass through `black_box`, so nothing is folded at compile time.

use crate::meter::{span, Calibration};
use core::hint::black_box;
use isnc_core::array::steering;
use isnc_core::pipeline::{an_beam, Pipeline};
use isnc_core::recording::SlotInput;
use isnc_core::sensing;
use isnc_core::state::{position, OwnState};
use isnc_core::tracking::Tracker;
use nalgebra::{Matrix4, Vector6};

/// Number of kernels [`measure`] reports.
pub const KERNELS: usize = 16;

/// Meters the kernels; returns (name, instructions) for each. Not inlined, so its frame is not
/// part of the pipeline run's stack.
#[inline(never)]
pub fn measure(
    calibration: &Calibration,
    pipeline: &Pipeline<f32>,
    last: &SlotInput,
) -> Result<[(&'static str, u64); KERNELS], isnc_core::Error> {
    let n = |t: u64| calibration.instructions(t);
    let params = *pipeline.params();
    let own = OwnState {
        q: last.own.q,
        v: last.own.v,
    };
    let mut t = *pipeline.tracker();
    t.predict();
    let x = *t.predicted();
    let az = t.config().azimuth;
    let dq = position(&x) - own.q;
    let phase = black_box(dq.x / dq.norm());

    let (_, sincos) = span(|| libm::sincosf(black_box(phase)));
    let (_, atan2) = span(|| libm::atan2f(black_box(dq.x), black_box(dq.y)));
    let (_, sqrt) = span(|| libm::sqrtf(black_box(dq.norm_squared())));
    let (_, steer) = span(|| steering(black_box(&dq)));
    let (beam, _) = span(|| an_beam(&params, black_box(&x), &own));
    let (_, snr) = span(|| sensing::mf_snr(&params, black_box(&own.q), &position(&x), &beam.w_e));
    let (_, lin) = span(|| sensing::linearize(az, black_box(&x), &own));
    let (_, var) = span(|| sensing::unit_snr_variances(&params, az, black_box(&x), &own));
    let p = *t.predicted_covariance();
    let (_, chol6) = span(|| black_box(p).cholesky());
    let (_, mat6) = span(|| black_box(p) * black_box(p));
    let (_, asym) = span(|| {
        let p = black_box(p);
        (p - p.transpose()).abs().max()
    });
    let (_, amax) = span(|| black_box(p).abs().max());
    let (_, amax_loop) = span(|| {
        black_box(p)
            .iter()
            .fold(0.0f32, |m, x| if x.abs() > m { x.abs() } else { m })
    });
    let (_, amax_slice) = span(|| {
        black_box(p)
            .as_slice()
            .iter()
            .fold(0.0f32, |m, x| if x.abs() > m { x.abs() } else { m })
    });
    let s4: Matrix4<f32> = p.fixed_view::<4, 4>(0, 0).into_owned();
    let (_, chol4) = span(|| black_box(s4).cholesky());

    let truth = x + Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    let z = sensing::measure(az, &truth, &own)?;
    let mut cfg = *t.config();
    cfg.iterations = 1;
    let mut plain = Tracker::new(
        cfg,
        *pipeline.tracker().estimate(),
        *pipeline.tracker().covariance(),
    )?;
    plain.predict();
    let mut iterated = t;
    let (r1, upd1) = span(|| plain.update(&params, Some(black_box(&z)), &own, &beam.w_e));
    let (rn, updn) = span(|| iterated.update(&params, Some(black_box(&z)), &own, &beam.w_e));
    r1?;
    rn?;
    Ok([
        ("libm sincosf", n(sincos)),
        ("libm atan2f", n(atan2)),
        ("libm sqrtf", n(sqrt)),
        ("steering vector (16)", n(steer)),
        ("mf_snr (steering + gain)", n(snr)),
        ("linearize g, G", n(lin)),
        ("unit_snr_variances", n(var)),
        ("cholesky 6x6", n(chol6)),
        ("cholesky 4x4", n(chol4)),
        ("matrix product 6x6 * 6x6", n(mat6)),
        ("symmetry check: (P - P^T).abs().max()", n(asym)),
        ("P.abs().max() (6x6)", n(amax)),
        ("the same max as P.iter().fold(..)", n(amax_loop)),
        (
            "the same max as P.as_slice().iter().fold(..)",
            n(amax_slice),
        ),
        ("update, plain EKF (1 iteration)", n(upd1)),
        ("update, iterated as configured", n(updn)),
    ])
}
