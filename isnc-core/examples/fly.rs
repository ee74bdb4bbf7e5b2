//! A firmware's control loop on the host: the on-board state built from nothing but isnc-core's
//! API (its re-exported nalgebra included), then a slot per control cycle, split-phase:
//! `Pipeline::plan` gives what to fly and transmit, the "radio" (here a small simulated world:
//! the E-UAV on a straight leg, the echo with the model's noise at the MF SNR the transmitted
//! AN beam gets) returns the reception, and `Pipeline::finish` updates the track.
//!
//! ```text
//! cargo run -p isnc-core --example fly
//! ```
//!
//! Everything in `Firmware` is what flies (no `std`, no heap, `f32`); `World` stands in for the
//! radio and the INS, and `main` prints.

use isnc_core::nalgebra::{Matrix6, Vector3, Vector4, Vector6};
use isnc_core::pipeline::{OnBoard, Reception, SlotScratch, Unmetered};
use isnc_core::{sensing, state, Config, Decision, Error, Mission, NavConfig, Onboard};
use isnc_core::{OwnState, Params, Pipeline, TargetState, TrackerConfig};

/// Slots to fly.
const SLOTS: u32 = 20;

/// What the flight computer keeps: the pipeline (on-board state and own state) and the slot's
/// work space, which a firmware puts in static memory (~3.8 KiB).
struct Firmware {
    pipeline: Pipeline<f32>,
    scratch: SlotScratch<f32>,
}

/// What the firmware hands the radio in one slot: the flight to fly and the AN beam to
/// transmit (the users' beams go to the radio the same way, `plan.precoders.w`).
struct Transmission {
    flight: OwnState<f32>,
    beam: isnc_core::array::Steering<f32>,
    served: usize,
}

impl Firmware {
    /// The mission's configuration, validated by the core: a bad GU or parameter is an error
    /// here, before take-off.
    fn new(
        users: &[Vector3<f32>],
        x0: TargetState<f32>,
        start: OwnState<f32>,
    ) -> Result<Self, Error> {
        let mut params = Params::table_i();
        params.users = users.len();
        let config = Config::new(
            params,
            users,
            Mission::paper(),
            TrackerConfig::paper(),
            NavConfig::paper(),
        )?;
        let sd = Vector6::new(5.0f32, 5.0, 5.0, 1.0, 1.0, 1.0);
        let p0 = Matrix6::from_diagonal(&sd.component_mul(&sd));
        let onboard = Onboard::new(config, x0, p0)?;
        Ok(Self {
            pipeline: Pipeline::new(onboard, start)?,
            scratch: SlotScratch::new(params),
        })
    }

    /// Phase 1 of slot `n`, then the radio (`radio`: transmit, wait for the echo, read the INS),
    /// then phase 2. Returns the decision.
    fn slot(
        &mut self,
        n: u32,
        radio: impl FnOnce(&Transmission) -> Reception<f32>,
    ) -> Decision<f32> {
        let plan = self
            .pipeline
            .plan(&mut self.scratch, n, &mut OnBoard, &mut Unmetered);
        let tx = Transmission {
            flight: plan.flight.own(),
            beam: *plan.sensing_beam,
            served: plan.precoders.served_count(),
        };
        let rx = radio(&tx);
        self.pipeline
            .finish(plan, &rx, &mut OnBoard, &mut Unmetered)
    }
}

/// The world: the E-UAV's true state, and a deterministic Gaussian stream for the echo noise.
struct World {
    params: Params<f32>,
    eve: TargetState<f32>,
    seed: u64,
}

impl World {
    /// A standard normal draw (Box-Muller on a 64-bit LCG: enough for an example).
    fn normal(&mut self) -> f32 {
        let mut uniform = || {
            self.seed = self
                .seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (u, v) = (uniform(), uniform());
        ((-2.0 * u.ln()).sqrt() * (core::f64::consts::TAU * v).cos()) as f32
    }

    /// One slot: the E-UAV moves on, the I-UAV flies the plan exactly (a perfect INS), and the
    /// echo of the transmitted beam is g_n plus noise of the model's variance at its MF SNR.
    fn transmit(&mut self, tx: &Transmission) -> Reception<f32> {
        let dt = self.params.slot_s;
        let v = state::velocity(&self.eve);
        for i in 0..3 {
            self.eve[i] += v[i] * dt;
        }
        let own = tx.flight;
        let q_e = state::position(&self.eve);
        let model = TrackerConfig::<f32>::paper().azimuth;
        let echo = (|| {
            let snr = sensing::mf_snr(&self.params, &own.q, &q_e, &tx.beam).ok()?;
            let g = sensing::measure(model, &self.eve, &own).ok()?;
            let var = sensing::unit_snr_variances(&self.params, model, &self.eve, &own).ok()? / snr;
            let noise = Vector4::from_fn(|i, _| var[i].sqrt() * self.normal());
            let mut z = g + noise;
            z[2] = sensing::wrap_angle(z[2]);
            (snr > 0.0).then_some(z)
        })();
        Reception { own, echo }
    }
}

fn main() -> Result<(), Error> {
    let users = [
        Vector3::new(100.0, 120.0, 0.0),
        Vector3::new(380.0, 90.0, 0.0),
        Vector3::new(250.0, 420.0, 0.0),
        Vector3::new(60.0, 350.0, 0.0),
    ];
    // The E-UAV flies west at 5 m/s; the first estimate is 10 m and 1 m/s off.
    let eve = Vector6::new(400.0, 300.0, 80.0, -5.0, 0.0, 0.0);
    let x0 = eve + Vector6::new(6.0, -6.0, 5.0, 1.0, -1.0, 0.0);
    let start = OwnState {
        q: Vector3::new(250.0, 200.0, 60.0),
        v: Vector3::zeros(),
    };
    let mut firmware = Firmware::new(&users, x0, start)?;
    let mut world = World {
        params: *firmware.pipeline.onboard().params(),
        eve,
        seed: 2024,
    };
    println!("slot  served  position error (m)  Tr C_e  I-UAV at (m)");
    let mut worst = 0.0f32;
    for n in 1..=SLOTS {
        let mut served = 0;
        let decision = firmware.slot(n, |tx| {
            served = tx.served;
            world.transmit(tx)
        });
        let error = (state::position(&decision.estimate) - state::position(&world.eve)).norm();
        let q = firmware.pipeline.own().q;
        println!(
            "{n:4}  {served:6}  {error:18.3}  {:6.3}  ({:.1}, {:.1}, {:.1}){}",
            decision.covariance_trace,
            q.x,
            q.y,
            q.z,
            if decision.has_error() {
                "  (fallback)"
            } else {
                ""
            }
        );
        if n > 5 {
            worst = worst.max(error);
        }
        assert_eq!(served, decision.served.len());
    }
    println!("worst position error after slot 5: {worst:.3} m");
    // The echoes hold the track: the 10 m initial error is gone within a few slots.
    assert!(worst < 1.0, "the track drifted: {worst} m");
    // A GU 5 km outside the area is refused before take-off.
    let far = [Vector3::new(-5000.0, 120.0, 0.0)];
    match Firmware::new(&far, x0, start) {
        Err(e) => println!("a GU at x = -5 km: {e}"),
        Ok(_) => panic!("a GU 5 km outside the area was accepted"),
    }
    Ok(())
}
