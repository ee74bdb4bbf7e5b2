//! The training curve (loss per epoch, as the paper's Fig. ChannelPredictModel_Training), PNG and
//! SVG, and its CSV.

use crate::error::{Error, Result};
use crate::output::write_atomic;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Loss of one training epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochLoss {
    /// Mean minibatch loss during the epoch.
    pub train: f64,
    /// Loss on the held-out set after the epoch (reported only, never used for a decision).
    pub heldout: f64,
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, curve: &[EpochLoss]) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let finite = curve
        .iter()
        .flat_map(|e| [e.train, e.heldout])
        .filter(|x| x.is_finite() && *x > 0.0);
    let lo = finite.clone().fold(f64::INFINITY, f64::min).max(1e-6);
    let hi = finite.fold(0.0, f64::max).max(lo * 10.0);
    let epochs = curve.len().max(2);
    let mut chart = ChartBuilder::on(&root)
        .caption("Training of the error-bound DNN", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(1..epochs, (lo * 0.8..hi * 1.25).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("loss 1/2 |t~ - t|^2 (standardized ln ratio)")
        .y_label_formatter(&|y| format!("{y:.3}"))
        .light_line_style(TRANSPARENT)
        .draw()
        .map_err(|e| e.to_string())?;
    let series = |f: fn(&EpochLoss) -> f64| {
        curve
            .iter()
            .enumerate()
            .map(move |(i, e)| (i + 1, f(e)))
            .filter(|(_, y)| y.is_finite() && *y > 0.0)
            .collect::<Vec<_>>()
    };
    chart
        .draw_series(LineSeries::new(series(|e| e.train), BLUE.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("training")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(LineSeries::new(series(|e| e.heldout), RED.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("held-out")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Writes `training-curve.png`, `training-curve.svg` and `training-loss.csv` into `dir`, each
/// atomically (the PNG is drawn into a temporary file in `dir` and renamed).
pub fn write(dir: &Path, curve: &[EpochLoss]) -> Result<()> {
    let png = dir.join("training-curve.png");
    let tmp = dir.join(format!(".training-curve.png.tmp{}.png", std::process::id()));
    let plot = |path: &Path, message| Error::Plot {
        path: path.to_path_buf(),
        message,
    };
    draw(
        BitMapBackend::new(&tmp, (800, 500)).into_drawing_area(),
        curve,
    )
    .map_err(|m| {
        let _ = std::fs::remove_file(&tmp);
        plot(&png, m)
    })?;
    std::fs::rename(&tmp, &png).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(&png, e)
    })?;
    let svg = dir.join("training-curve.svg");
    let mut text = String::new();
    draw(
        SVGBackend::with_string(&mut text, (800, 500)).into_drawing_area(),
        curve,
    )
    .map_err(|m| plot(&svg, m))?;
    write_atomic(&svg, text.as_bytes())?;
    let csv = dir.join("training-loss.csv");
    let mut text = String::from("epoch,train_loss,heldout_loss\n");
    for (i, e) in curve.iter().enumerate() {
        text.push_str(&format!("{},{:.6e},{:.6e}\n", i + 1, e.train, e.heldout));
    }
    write_atomic(&csv, text.as_bytes())
}
