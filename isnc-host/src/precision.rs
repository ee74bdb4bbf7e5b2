//! The scalar the core runs in on the host: `f32`, the flight computer's arithmetic, or `f64`
//! (the world and the references are always `f64`); and the core's allocation of a host problem
//! in either.

use crate::error::Result;
use isnc_core::allocation::{self, SlotProblem};
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;

/// The scalar the core runs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Precision {
    /// Single precision, as on the flight computer.
    F32,
    /// Double precision.
    F64,
}

impl Precision {
    /// The core's allocation of `problem` computed in this precision (the problem rounded to
    /// it): the precoders (exact in `f64`), K~ and the correlation order.
    pub fn allocate(
        self,
        problem: &SlotProblem<f64>,
    ) -> Result<(Precoders<f64>, usize, [usize; K_MAX])> {
        Ok(match self {
            Precision::F32 => {
                let a = allocation::allocate(&problem.cast::<f32>())?;
                (a.precoders.cast(), a.served, a.order)
            }
            Precision::F64 => {
                let a = allocation::allocate(problem)?;
                (a.precoders, a.served, a.order)
            }
        })
    }
}
