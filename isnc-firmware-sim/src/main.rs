//! isnc-core on a Cortex-M4F (QEMU mps2-an386): a smoke run of the EKF slot that proves the core
//! links without an allocator, then exits through semihosting. The full per-slot pipeline with
//! instruction counts is the firmware issue's work.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use isnc_core::array::steering;
use isnc_core::params::Params;
use isnc_core::state::OwnState;
use isnc_core::tracking::{Tracker, TrackerConfig};
use nalgebra::{Matrix6, Vector3, Vector6};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

fn run() -> Result<f32, isnc_core::Error> {
    let params = Params::<f32>::table_i();
    params.validate()?;
    let truth = Vector6::new(100.0f32, 120.0, 50.0, 5.0, 0.0, 0.0);
    let own = OwnState {
        q: Vector3::new(250.0f32, 250.0, 75.0),
        v: Vector3::zeros(),
    };
    let mut tracker = Tracker::new(
        TrackerConfig::paper(params.slot_s),
        truth + Vector6::new(3.0, -2.0, 1.0, 0.5, 0.0, 0.0),
        Matrix6::from_diagonal(&Vector6::new(25.0, 25.0, 25.0, 1.0, 1.0, 1.0)),
    )?;
    tracker.predict();
    let dq = tracker.predicted().fixed_rows::<3>(0) - own.q;
    let w_e = steering(&dq)? / nalgebra::Complex::new(4.0, 0.0);
    let z =
        isnc_core::sensing::measure(tracker.config().azimuth, &(tracker.predicted() * 1.0), &own)?;
    tracker.update(&params, Some(&z), &own, &w_e)?;
    Ok(tracker.covariance().trace())
}

#[entry]
fn main() -> ! {
    match run() {
        Ok(trace) => {
            hprintln!("isnc-firmware-sim: slot ok, trace C_e = {}", trace);
            debug::exit(debug::EXIT_SUCCESS);
        }
        Err(e) => {
            hprintln!("isnc-firmware-sim: error: {}", e);
            debug::exit(debug::EXIT_FAILURE);
        }
    }
    loop {
        cortex_m::asm::wfi();
    }
}
