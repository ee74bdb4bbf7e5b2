//! The per-slot pipeline of DESIGN §2 as a sequence of separately metered stages, run on a
//! [`recording`](crate::recording): the same code runs on the flight computer (the firmware meters
//! each stage in instructions) and on the host (unmetered, to compare the decisions).
//!
//! Per slot n, from the recorded own state alpha_b[n] and echo beta_e[n]:
//!
//! 1. [`Stage::Predict`]: alpha_e[n|n-1] = F alpha_e[n-1], C_e[n|n-1] = F C_e[n-1] F^T + Q_alpha
//!    (eq. StatePrediction, CovarianceMatrixPrediction).
//! 2. [`Stage::Wiretap`]: the direction of the predicted wiretap channel (eq. PredictedChannel)
//!    a_e = a(q_e[n|n-1] - q_b[n]) (eq. UPASteeringVector) and the AN beam along it with all the
//!    power, w_e = sqrt(p_max / M_b^t) a_e, with its beam gain |a_e^H w_e|^2 ([`an_beam`]).
//! 3. [`Stage::Update`]: the EKF update with the echo (eq. StateTracking, KalmanGain,
//!    CovPosteriorMSE), iterated as configured; a missed echo is a predict-only slot.
//!
//! **Adding a stage** (navigation, the DNN error bound, the allocation): add a variant to
//! [`Stage`] (and to [`Stage::ALL`]), call it inside [`Pipeline::run_slot`] through
//! `meter.measure(Stage::X, || ...)`, and put its outputs in [`Decision`] (the fields
//! `acceleration` and `served` are already there, printed as `-` while unset). The firmware
//! prints one instruction count per entry of [`Stage::ALL`] and the host runner compares
//! whatever [`Decision`]'s `Display` prints, so nothing else needs to change.

use crate::array::{steering, Steering};
use crate::params::{Params, M_TX};
use crate::recording::{Header, SlotInput};
use crate::state::{position, OwnState, TargetState};
use crate::tracking::{Tracker, UpdateKind, UpdateReport};
use crate::{Error, Real, K_MAX};
use core::fmt;
use nalgebra::{Complex, Vector3};

/// One separately metered stage of the slot, in execution order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// EKF prediction (eq. StatePrediction, CovarianceMatrixPrediction).
    Predict,
    /// Predicted wiretap direction and the AN beam along it ([`an_beam`]).
    Wiretap,
    /// EKF update with the slot's echo (eq. StateTracking).
    Update,
}

impl Stage {
    /// Every stage, in execution order.
    pub const ALL: [Stage; 3] = [Stage::Predict, Stage::Wiretap, Stage::Update];
    /// Number of stages.
    pub const COUNT: usize = Stage::ALL.len();

    /// Short name (used in the firmware's output and the reports).
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Predict => "predict",
            Stage::Wiretap => "wiretap",
            Stage::Update => "update",
        }
    }

    /// Position in [`Stage::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Measures the cost of each stage: the firmware counts instructions, the host does nothing.
pub trait Meter {
    /// Runs `f` (the whole of stage `stage`) and returns its result.
    fn measure<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R;
}

/// The meter that measures nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unmetered;

impl Meter for Unmetered {
    #[inline(always)]
    fn measure<R>(&mut self, _stage: Stage, f: impl FnOnce() -> R) -> R {
        f()
    }
}

/// The AN beam of a slot: all power as AN toward the predicted E-UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnBeam<T: Real> {
    /// The precoder w_e = sqrt(p_max / M_b^t) a_e (zero if the direction is degenerate).
    pub w_e: Steering<T>,
    /// Beam gain |a_e^H w_e|^2 toward the predicted E-UAV (W); M_b^t p_max for a full beam.
    pub gain: T,
}

/// The AN beam toward the predicted E-UAV position of `predicted` from own position `own.q`,
/// with all of p_max: w_e = sqrt(p_max / M_b^t) a(q_e[n|n-1] - q_b[n]) (eq. UPASteeringVector).
/// A degenerate direction (the UAVs coincide, or a non-finite prediction) gives the zero beam,
/// whose echo carries no signal (the update then makes a predict-only slot).
pub fn an_beam<T: Real>(
    params: &Params<T>,
    predicted: &TargetState<T>,
    own: &OwnState<T>,
) -> AnBeam<T> {
    match steering(&(position(predicted) - own.q)) {
        Ok(a) => {
            let amplitude = (params.p_max / T::lit(M_TX as f64)).sqrt();
            let w_e = a * Complex::new(amplitude, T::zero());
            AnBeam {
                gain: a.dotc(&w_e).norm_sqr(),
                w_e,
            }
        }
        Err(_) => AnBeam {
            w_e: Steering::zeros(),
            gain: T::zero(),
        },
    }
}

/// What the pipeline decided in one slot (the firmware prints it; the host compares it).
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<T: Real> {
    /// Slot index n.
    pub n: u32,
    /// Commanded acceleration a[n] (`None` until the navigation stage is in the pipeline).
    pub acceleration: Option<Vector3<T>>,
    /// Indices of the served users (empty until the allocation stage is in the pipeline).
    pub served: heapless::Vec<u8, K_MAX>,
    /// The AN beam of the slot.
    pub beam: AnBeam<T>,
    /// Posterior estimate alpha_e[n].
    pub estimate: TargetState<T>,
    /// Tr C_e[n].
    pub covariance_trace: T,
    /// The update's report, or the core error that made the slot predict-only.
    pub update: Result<UpdateReport<T>, Error>,
}

fn kind_name(kind: UpdateKind) -> &'static str {
    match kind {
        UpdateKind::Missed => "missed",
        UpdateKind::NoSignal => "no-signal",
        UpdateKind::Accepted => "accepted",
        UpdateKind::Readmitted => "readmitted",
        UpdateKind::Rejected => "rejected",
        UpdateKind::Reinitialized => "reinitialized",
    }
}

fn list<T: fmt::Display>(f: &mut fmt::Formatter<'_>, xs: impl Iterator<Item = T>) -> fmt::Result {
    let mut first = true;
    for x in xs {
        if !first {
            f.write_str(",")?;
        }
        first = false;
        write!(f, "{x}")?;
    }
    if first {
        f.write_str("-")?;
    }
    Ok(())
}

/// One line of space-separated `key=value` tokens, reals in `{}` format (for `f32` the shortest
/// representation that parses back to the same bits, so equal text means equal bits):
/// `n=.. update=.. nis=.. snr=.. gain=.. tr=.. est=x,y,z,vx,vy,vz accel=.. served=..`, unset
/// outputs as `-`; after a core error `update=error` and, last, `error=<message>`.
impl<T: Real + fmt::Display> fmt::Display for Decision<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "n={} update=", self.n)?;
        let (nis, snr) = match &self.update {
            Ok(r) => {
                f.write_str(kind_name(r.kind))?;
                (r.nis, r.snr)
            }
            Err(_) => {
                f.write_str("error")?;
                (T::zero(), T::zero())
            }
        };
        write!(
            f,
            " nis={nis} snr={snr} gain={} tr={} est=",
            self.beam.gain, self.covariance_trace
        )?;
        list(f, self.estimate.iter())?;
        f.write_str(" accel=")?;
        match &self.acceleration {
            Some(a) => list(f, a.iter())?,
            None => f.write_str("-")?,
        }
        f.write_str(" served=")?;
        list(f, self.served.iter())?;
        if let Err(e) = &self.update {
            write!(f, " error={e}")?;
        }
        Ok(())
    }
}

/// The pipeline's state across slots: the parameters, the users and the tracker.
#[derive(Debug, Clone, Copy)]
pub struct Pipeline<T: Real> {
    params: Params<T>,
    users: [Vector3<T>; K_MAX],
    tracker: Tracker<T>,
}

fn cast3<T: Real>(v: &Vector3<f32>) -> Vector3<T> {
    v.map(|x| T::lit(f64::from(x)))
}

impl<T: Real> Pipeline<T> {
    /// The pipeline at slot 0 of a recording (parameters validated, tracker at x0, p0).
    pub fn new(header: &Header) -> Result<Self, Error> {
        let params: Params<T> = header.params.cast();
        params.validate()?;
        let mut users = [Vector3::zeros(); K_MAX];
        for (u, h) in users.iter_mut().zip(header.users.iter()) {
            *u = cast3(h);
        }
        let tracker = Tracker::new(
            header.tracker.cast(),
            header.x0.map(|x| T::lit(f64::from(x))),
            header.p0.map(|x| T::lit(f64::from(x))),
        )?;
        Ok(Self {
            params,
            users,
            tracker,
        })
    }

    /// The parameters (in `T`).
    pub fn params(&self) -> &Params<T> {
        &self.params
    }

    /// The GU positions (in `T`; entries past `params.users` are zero).
    pub fn users(&self) -> &[Vector3<T>; K_MAX] {
        &self.users
    }

    /// The tracker (posterior of the last slot).
    pub fn tracker(&self) -> &Tracker<T> {
        &self.tracker
    }

    /// Runs every stage of slot `input.n`, each inside `meter`, and returns the decision. Never
    /// fails: a core error in the update leaves the tracker at the prediction (a predict-only
    /// slot) and is reported in [`Decision::update`].
    pub fn run_slot<M: Meter>(&mut self, input: &SlotInput, meter: &mut M) -> Decision<T> {
        let own = OwnState {
            q: cast3(&input.own.q),
            v: cast3(&input.own.v),
        };
        let echo = input.echo.map(|z| z.map(|x| T::lit(f64::from(x))));
        let tracker = &mut self.tracker;
        meter.measure(Stage::Predict, || tracker.predict());
        let predicted = *self.tracker.predicted();
        let params = &self.params;
        let beam = meter.measure(Stage::Wiretap, || an_beam(params, &predicted, &own));
        let tracker = &mut self.tracker;
        let update = meter.measure(Stage::Update, || {
            tracker.update(params, echo.as_ref(), &own, &beam.w_e)
        });
        Decision {
            n: input.n,
            acceleration: None,
            served: heapless::Vec::new(),
            beam,
            estimate: *self.tracker.estimate(),
            covariance_trace: self.tracker.covariance().trace(),
            update,
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::sensing::{measure, AzimuthModel};
    use crate::tracking::TrackerConfig;
    use nalgebra::{Matrix6, Vector6};
    use std::string::ToString;

    fn header() -> Header {
        let params = Params::<f32>::table_i();
        Header {
            slots: 5,
            params,
            users: [Vector3::new(100.0, 100.0, 0.0); K_MAX],
            tracker: TrackerConfig::paper(1.0),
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
    fn every_stage_runs_once_in_order_and_the_estimate_follows_the_echo() {
        let h = header();
        let mut p = Pipeline::<f64>::new(&h).unwrap();
        let own = OwnState {
            q: Vector3::new(250.0f32, 250.0, 75.0),
            v: Vector3::zeros(),
        };
        let truth = Vector6::new(106.0f32, 119.0, 50.5, 5.0, 0.0, 0.0);
        let z = measure(AzimuthModel::Full, &truth, &own).unwrap();
        let mut meter = Counting([0; Stage::COUNT], heapless::Vec::new());
        let d = p.run_slot(
            &SlotInput {
                n: 1,
                own,
                echo: Some(z),
            },
            &mut meter,
        );
        assert_eq!(meter.0, [1; Stage::COUNT]);
        assert_eq!(meter.1.as_slice(), &Stage::ALL);
        assert_eq!(d.update.unwrap().kind, UpdateKind::Accepted);
        // Full beam toward the prediction: |a^H w|^2 = M (p_max / M) M = M p_max = 16 W.
        assert!((d.beam.gain - 16.0).abs() < 1e-9, "{}", d.beam.gain);
        // The same as driving the tracker by hand with the same beam.
        let mut t = Tracker::new(
            h.tracker.cast::<f64>(),
            h.x0.map(f64::from),
            h.p0.map(f64::from),
        )
        .unwrap();
        t.predict();
        let own64 = OwnState {
            q: own.q.map(f64::from),
            v: own.v.map(f64::from),
        };
        let w = an_beam(&h.params.cast(), t.predicted(), &own64).w_e;
        t.update(&h.params.cast(), Some(&z.map(f64::from)), &own64, &w)
            .unwrap();
        assert_eq!(d.estimate, *t.estimate());
        assert_eq!(d.covariance_trace, t.covariance().trace());
        // The echo pulls the estimate toward the truth (prior error 1.5 m).
        let err = (position(&d.estimate) - position(&truth.map(f64::from))).norm();
        assert!(err < 0.75, "position error {err}");
        assert!(d.covariance_trace < 0.5 * t.predicted_covariance().trace());
        // A missed echo is predict-only: the estimate is the prediction.
        let d2 = p.run_slot(
            &SlotInput {
                n: 2,
                own,
                echo: None,
            },
            &mut Unmetered,
        );
        assert_eq!(d2.update.unwrap().kind, UpdateKind::Missed);
        assert_eq!(d2.estimate, *p.tracker().predicted());
    }

    #[test]
    fn the_line_format_round_trips_f32_bits_and_names_errors() {
        let h = header();
        let mut p = Pipeline::<f32>::new(&h).unwrap();
        let own = OwnState {
            q: Vector3::new(250.0f32, 250.0, 75.0),
            v: Vector3::zeros(),
        };
        let d = p.run_slot(
            &SlotInput {
                n: 3,
                own,
                echo: None,
            },
            &mut Unmetered,
        );
        let line = d.to_string();
        assert!(line.starts_with("n=3 update=missed nis=0 snr=0 gain=16 tr="));
        assert!(line.ends_with(" accel=- served=-"), "{line}");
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
                own,
                echo: Some(nalgebra::Vector4::new(f32::NAN, 0.0, 0.0, 0.0)),
            },
            &mut Unmetered,
        );
        let line = d.to_string();
        assert!(line.contains("update=error"), "{line}");
        assert!(line.ends_with("error=measurement is not finite"), "{line}");
        assert_eq!(d.estimate, *p.tracker().predicted());
    }

    #[test]
    fn a_degenerate_direction_gives_the_zero_beam() {
        let params = Params::<f64>::table_i();
        let x = Vector6::new(10.0, 10.0, 60.0, 0.0, 0.0, 0.0);
        let own = OwnState {
            q: Vector3::new(10.0, 10.0, 60.0),
            v: Vector3::zeros(),
        };
        let b = an_beam(&params, &x, &own);
        assert_eq!(b.gain, 0.0);
        assert_eq!(b.w_e, Steering::zeros());
    }
}
