//! A recording replayed through the [`Pipeline`]: what the firmware runs, and the host's `f32`
//! replay it is compared with. The recorded slot input is the transmission: the own state the INS
//! reported after the flight and the echo, whatever was transmitted; every stage is the
//! on-board one.

use super::{Header, SlotInput};
use crate::onboard::Onboard;
use crate::pipeline::{Decision, Meter, OnBoard, Pipeline, Reception, SlotScratch};
use crate::{cast, Error, Real};

/// The pipeline at a recording's header (the own state it keeps is the last recorded one;
/// slot 1: the header's start state).
#[derive(Debug, Clone, Copy)]
pub struct Replay<T: Real> {
    pipeline: Pipeline<T>,
}

impl<T: Real> Replay<T> {
    /// The replay at slot 0 of a recording (its validated configuration in `T`, tracker at
    /// x0, p0, the own state at the header's start state).
    pub fn new(header: &Header) -> Result<Self, Error> {
        let onboard = Onboard::new(
            header.config.cast()?,
            header.x0.map(cast),
            header.p0.map(cast),
        )?;
        Ok(Self {
            pipeline: Pipeline::new(onboard, header.start.cast())?,
        })
    }

    /// The on-board state (configuration, tracker, navigator).
    pub fn onboard(&self) -> &Onboard<T> {
        self.pipeline.onboard()
    }

    /// The own state navigation plans the next slot from (the last recorded one).
    pub fn own_prev(&self) -> &crate::state::OwnState<T> {
        self.pipeline.own()
    }

    /// Runs slot `input.n` through the pipeline, each stage inside `meter`: navigation from the
    /// previous recorded own state, the update at `input.own` with `input.echo`. Never fails: a
    /// stage error takes its fallback ([`crate::pipeline`]).
    pub fn run_slot<M: Meter>(&mut self, input: &SlotInput, meter: &mut M) -> Decision<T> {
        let mut scratch = SlotScratch::new(*self.pipeline.onboard().params());
        self.run_slot_in(&mut scratch, input, meter)
    }

    /// [`Replay::run_slot`] with the allocation stage's work space `scratch` (see
    /// [`Pipeline::plan`]; the firmware keeps it in static memory). The recorded slot is the
    /// transmission: whatever was planned, the reception is the recorded own state and echo.
    pub fn run_slot_in<M: Meter>(
        &mut self,
        scratch: &mut SlotScratch<T>,
        input: &SlotInput,
        meter: &mut M,
    ) -> Decision<T> {
        let plan = self.pipeline.plan(scratch, input.n, &mut OnBoard, meter);
        let rx = Reception {
            own: input.own.cast(),
            echo: input.echo.map(|z| z.map(cast)),
        };
        self.pipeline.finish(plan, &rx, &mut OnBoard, meter)
    }
}
#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::allocation::{self, SlotProblem};
    use crate::array::{dotc, Steering};
    use crate::channel::Precoders;
    use crate::config::Config;
    use crate::mission::Mission;
    use crate::navigation::{NavConfig, NavMode};
    use crate::params::Params;
    use crate::pipeline::{Stage, Unmetered};
    use crate::sensing::{measure, AzimuthModel};
    use crate::state::position;
    use crate::state::OwnState;
    use crate::tracking::TrackerConfig;
    use crate::tracking::UpdateKind;
    use crate::K_MAX;
    use nalgebra::Vector3;
    use nalgebra::{Matrix6, Vector6};
    use std::string::ToString;

    fn header() -> Header {
        let params = Params::<f32>::table_i();
        let users: [Vector3<f32>; K_MAX] =
            core::array::from_fn(|k| Vector3::new(40.0 * k as f32, 300.0 - 20.0 * k as f32, 0.0));
        let config = Config::new(
            params,
            &users,
            Mission::paper(),
            TrackerConfig::paper(),
            NavConfig::paper(),
        )
        .unwrap();
        Header {
            slots: 5,
            config,
            start: OwnState {
                q: Vector3::new(250.0, 250.0, 75.0),
                v: Vector3::zeros(),
            },
            x0: Vector6::new(100.0, 120.0, 50.0, 5.0, 0.0, 0.0),
            p0: Matrix6::from_diagonal(&Vector6::new(25.0, 25.0, 25.0, 1.0, 1.0, 1.0)),
        }
    }

    struct Counting([u32; Stage::COUNT], heapless::Vec<Stage, 8>);
    impl Meter for Counting {
        fn measure<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R {
            self.0[stage.index()] += 1;
            let _ = self.1.push(stage);
            f()
        }
    }

    #[test]
    fn every_stage_runs_once_in_order_and_matches_onboard_by_hand() {
        let h = header();
        let mut p = Replay::<f64>::new(&h).unwrap();
        let truth = Vector6::new(106.0f32, 119.0, 50.5, 5.0, 0.0, 0.0);
        // The recorded own state of slot 1: where the I-UAV flew (here: the start, held).
        let own = h.start;
        let z = measure(AzimuthModel::Full, &truth, &own).unwrap();
        let mut meter = Counting([0; Stage::COUNT], heapless::Vec::new());
        let input = SlotInput {
            n: 1,
            own,
            echo: Some(z),
        };
        let d = p.run_slot(&input, &mut meter);
        assert_eq!(meter.0, [1; Stage::COUNT]);
        assert_eq!(meter.1.as_slice(), &Stage::ALL);
        assert!(d.fallback.is_none(), "{:?}", d.fallback);
        assert_eq!(d.update.unwrap().kind, UpdateKind::Accepted);
        // The same as driving Onboard by hand: plan from the start state, feed at the recorded
        // state with the allocation's AN beam.
        let mut ob = Onboard::<f64>::new(
            h.config.cast().unwrap(),
            h.x0.map(f64::from),
            h.p0.map(f64::from),
        )
        .unwrap();
        let own64 = own.cast::<f64>();
        ob.predict();
        let nav = ob.navigate(&own64).unwrap();
        let planned = nav.own();
        let wiretap = ob.wiretap(&planned.q).unwrap();
        let sigma_h2 = ob.bound(&planned.q).unwrap();
        let info = ob.information(&planned).unwrap();
        let mut problem = SlotProblem::zeroed(*ob.params());
        ob.problem_into(&planned, &wiretap, sigma_h2, info, &mut problem)
            .unwrap();
        let alloc = allocation::allocate(&problem).unwrap();
        assert_eq!(d.acceleration, nav.acceleration);
        assert_eq!(d.nav_mode, nav.mode);
        assert_eq!(d.sigma_h2, Some(sigma_h2));
        assert_eq!(d.mse, Some(alloc.mse));
        assert_eq!(d.gain, alloc.sensing_gain);
        assert_eq!(d.served.len(), alloc.precoders.served_count());
        ob.update(&own64, Some(&z.map(f64::from)), &alloc.precoders.w_e)
            .unwrap();
        assert_eq!(d.estimate, *ob.tracker().estimate());
        // The beam gain is the allocation's |a_e^H w_e|^2, at most M p_max = 16 W.
        let g = dotc(&wiretap.a_e, &alloc.precoders.w_e).norm_sqr();
        assert!((g - d.gain).abs() <= 1e-9 * g.max(1.0), "{g} vs {}", d.gain);
        assert!(d.gain > 0.0 && d.gain <= 16.0 * (1.0 + 1e-9));
        // The echo pulls the estimate toward the truth (prior error 1.5 m).
        let err = (position(&d.estimate) - position(&truth.map(f64::from))).norm();
        assert!(err < 0.75, "position error {err}");
        // The next slot navigates from this slot's recorded own state.
        assert_eq!(*p.own_prev(), own64);
        let d2 = p.run_slot(
            &SlotInput {
                n: 2,
                own,
                echo: None,
            },
            &mut Unmetered,
        );
        assert_eq!(d2.update.unwrap().kind, UpdateKind::Missed);
        assert_eq!(d2.estimate, *p.onboard().tracker().predicted());
    }

    #[test]
    fn the_line_format_round_trips_f32_bits_and_names_errors() {
        let h = header();
        let mut p = Replay::<f32>::new(&h).unwrap();
        let d = p.run_slot(
            &SlotInput {
                n: 3,
                own: h.start,
                echo: None,
            },
            &mut Unmetered,
        );
        let line = d.to_string();
        assert!(
            line.starts_with("n=3 nav=strict update=missed nis=0 snr=0 gain="),
            "{line}"
        );
        assert!(!line.contains("error="), "{line}");
        let est = line
            .split(' ')
            .find_map(|t| t.strip_prefix("est="))
            .unwrap();
        let parsed: std::vec::Vec<f32> = est.split(',').map(|x| x.parse().unwrap()).collect();
        for (a, b) in parsed.iter().zip(d.estimate.iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        // A NaN echo is a core error: reported, the slot stays predict-only.
        let d = p.run_slot(
            &SlotInput {
                n: 4,
                own: h.start,
                echo: Some(nalgebra::Vector4::new(f32::NAN, 0.0, 0.0, 0.0)),
            },
            &mut Unmetered,
        );
        let line = d.to_string();
        assert!(line.contains("update=error"), "{line}");
        assert!(
            line.ends_with("error=update:measurement is not finite"),
            "{line}"
        );
        assert!(d.has_error());
        assert_eq!(d.estimate, *p.onboard().tracker().predicted());
    }

    #[test]
    fn a_navigation_error_brakes_within_c2_and_the_slot_goes_on() {
        let h = header();
        let mut p = Replay::<f32>::new(&h).unwrap();
        // Slot 1's INS report so far out that slot 2's navigation overflows in f32 (a start
        // state like it is refused by `Pipeline::new`).
        let mut wild = h.start;
        wild.q = Vector3::new(3e38, 3e38, 75.0);
        wild.v = Vector3::new(30.0, -1.0, 0.0);
        let slot = |n, own| SlotInput { n, own, echo: None };
        let d1 = p.run_slot(&slot(1, wild), &mut Unmetered);
        assert!(d1.fallback.is_none(), "{:?}", d1.fallback);
        let d = p.run_slot(&slot(2, h.start), &mut Unmetered);
        assert!(
            matches!(d.fallback, Some((Stage::Navigate, _))),
            "{:?}",
            d.fallback
        );
        assert_eq!(d.nav_mode, NavMode::Braking);
        // Braking: -v / delta clipped to a_max per axis.
        let a_max = h.config.params().a_max;
        assert_eq!(d.acceleration.x, -a_max.x.min(30.0));
        assert_eq!(d.acceleration.y, a_max.y.min(1.0));
        assert_eq!(d.acceleration.z, 0.0);
        assert!(d.to_string().contains(" error=navigate:"), "{d}");
        // Slot 3 plans from the recorded (sane) state again.
        let d3 = p.run_slot(&slot(3, h.start), &mut Unmetered);
        assert!(d3.fallback.is_none(), "{:?}", d3.fallback);
    }

    #[test]
    fn the_allocation_fallback_jams_with_all_power_toward_the_prediction() {
        let params = Params::<f64>::table_i();
        let mut a = Steering::<f64>::zeros();
        for (i, x) in a.as_mut_slice().iter_mut().enumerate() {
            *x = nalgebra::Complex::from_polar(1.0, 0.3 * i as f64);
        }
        let p = Precoders::jam_only(&a, params.p_max);
        // |a^H w|^2 = p_max ||a||^2 = 16 p_max for a unit-modulus steering vector.
        assert!((dotc(&a, &p.w_e).norm_sqr() - 16.0 * params.p_max).abs() < 1e-12);
        // Without a direction (the wiretap stage failed): the zero beam, gain 0.
        let z = Precoders::jam_only(&Steering::zeros(), params.p_max);
        assert_eq!(z.w_e, Steering::zeros());
        assert_eq!(dotc(&Steering::zeros(), &z.w_e).norm_sqr(), 0.0);
        assert!(p.served.iter().all(|s| !s));
    }
}
