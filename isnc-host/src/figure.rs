//! Figures as PNG and SVG (plotters): x-y line and scatter charts with optional confidence bands,
//! error bars and point labels, and heat maps; each saved twice, atomically (rendered to a
//! temporary file, then renamed).
//!
//! Lines that leave the axis ranges are clipped at the frame and the crossing is marked with a
//! cross (never drawn along the border); points outside are counted in the legend.

use crate::error::{Error, Result};
use crate::output::{commit, temp_path};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Points of a series or polyline.
pub(crate) type Points = Vec<(f64, f64)>;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Style {
    /// A polyline.
    Line,
    /// Markers only.
    Points,
    /// A dashed polyline.
    Dashed,
    /// A polyline with a marker on every point.
    LinePoints,
}

/// Marker shape of [`Style::Points`] and [`Style::LinePoints`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// Filled circle.
    Circle,
    /// Filled triangle.
    Triangle,
    /// Filled square.
    Square,
    /// Cross.
    Cross,
}

/// One named series of (x, y) points.
#[derive(Debug, Clone)]
pub(crate) struct Series {
    /// Legend label.
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// Marker shape (points styles).
    pub marker: Marker,
    /// Line width / marker size scale.
    pub width: u32,
    /// Fixed colour (None: the palette's next).
    pub color: Option<RGBColor>,
    /// Per point (y_lo, y_hi): drawn as a translucent band (lines) or vertical error bars
    /// (points); empty for none.
    pub y_bars: Vec<(f64, f64)>,
    /// Per point (x_lo, x_hi): horizontal error bars; empty for none.
    pub x_bars: Vec<(f64, f64)>,
    /// Per point text next to the marker; empty for none.
    pub labels: Vec<String>,
}

impl Series {
    /// A series from a name, points and style.
    pub(crate) fn new(name: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Self {
            name: name.into(),
            points,
            style,
            marker: Marker::Circle,
            width: 2,
            color: None,
            y_bars: Vec::new(),
            x_bars: Vec::new(),
            labels: Vec::new(),
        }
    }

    /// With this marker shape.
    pub(crate) fn marker(mut self, m: Marker) -> Self {
        self.marker = m;
        self
    }

    /// With this line width.
    pub(crate) fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }

    /// With this colour.
    pub(crate) fn color(mut self, c: RGBColor) -> Self {
        self.color = Some(c);
        self
    }

    /// With a y interval per point (a band for lines, error bars for points).
    pub(crate) fn y_bars(mut self, bars: Vec<(f64, f64)>) -> Self {
        self.y_bars = bars;
        self
    }

    /// With an x interval per point.
    pub(crate) fn x_bars(mut self, bars: Vec<(f64, f64)>) -> Self {
        self.x_bars = bars;
        self
    }

    /// With a text label per point.
    pub(crate) fn labels(mut self, labels: Vec<String>) -> Self {
        self.labels = labels;
        self
    }
}

/// A chart: title, axis labels, series, optional fixed ranges.
#[derive(Debug, Clone)]
pub(crate) struct Figure {
    /// Title on top.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The series, drawn in order with a fixed palette.
    pub series: Vec<Series>,
    /// x range (None: from the data).
    pub x_range: Option<(f64, f64)>,
    /// y range (None: from the data).
    pub y_range: Option<(f64, f64)>,
    /// Where the legend goes.
    pub legend: Legend,
}

/// Where a figure's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Legend {
    /// Upper right corner.
    UpperRight,
    /// Upper left corner.
    UpperLeft,
    /// Lower right corner.
    LowerRight,
    /// Bottom centre.
    LowerMiddle,
}

impl Legend {
    fn position(self) -> SeriesLabelPosition {
        match self {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::LowerMiddle => SeriesLabelPosition::LowerMiddle,
        }
    }
}

/// Distinct colours (Tableau 10 plus two): enough for the 8 series of the largest figure.
pub(crate) const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(0, 0, 0),
];

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + 2.0 * pad)
}

fn inside(p: (f64, f64), xs: (f64, f64), ys: (f64, f64)) -> bool {
    p.0 >= xs.0 && p.0 <= xs.1 && p.1 >= ys.0 && p.1 <= ys.1
}

/// Clips the segment a-b to the box (Liang-Barsky); None when it misses the box.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    xs: (f64, f64),
    ys: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-dx, a.0 - xs.0),
        (dx, xs.1 - a.0),
        (-dy, a.1 - ys.0),
        (dy, ys.1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then_some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// A polyline clipped to the box: the pieces inside, and the points where it crosses the frame.
pub(crate) fn clip_polyline(
    points: &[(f64, f64)],
    xs: (f64, f64),
    ys: (f64, f64),
) -> (Vec<Points>, Points) {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut crossings = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    if pts.len() == 1 && inside(pts[0], xs, ys) {
        pieces.push(pts.clone());
    }
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        match clip_segment(a, b, xs, ys) {
            Some((ca, cb)) => {
                if current.is_empty() {
                    if !inside(a, xs, ys) {
                        crossings.push(ca);
                    }
                    current.push(ca);
                }
                current.push(cb);
                if !inside(b, xs, ys) {
                    crossings.push(cb);
                    pieces.push(std::mem::take(&mut current));
                }
            }
            None => {
                if !current.is_empty() {
                    pieces.push(std::mem::take(&mut current));
                }
            }
        }
    }
    if !current.is_empty() {
        pieces.push(current);
    }
    (pieces, crossings)
}

impl Figure {
    /// A figure with no series yet.
    pub(crate) fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            x_range: None,
            y_range: None,
            legend: Legend::UpperRight,
        }
    }

    /// Adds a series.
    pub(crate) fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// Writes `stem.png` and `stem.svg` atomically; returns both paths.
    pub(crate) fn save(&self, stem: &Path) -> Result<[PathBuf; 2]> {
        save_both(stem, self)
    }
}

/// Something drawn on any plotters backend.
trait Draw {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String>;
}

impl Draw for Figure {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String> {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let xs = self.x_range.unwrap_or_else(|| {
            span(self.series.iter().flat_map(|s| {
                s.points
                    .iter()
                    .map(|p| p.0)
                    .chain(s.x_bars.iter().flat_map(|b| [b.0, b.1]))
            }))
        });
        let ys = self.y_range.unwrap_or_else(|| {
            span(self.series.iter().flat_map(|s| {
                s.points
                    .iter()
                    .map(|p| p.1)
                    .chain(s.y_bars.iter().flat_map(|b| [b.0, b.1]))
            }))
        });
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        let clamp = |v: f64, r: (f64, f64)| v.clamp(r.0, r.1);
        let mut next = 0;
        for s in &self.series {
            let color = s.color.unwrap_or_else(|| {
                let c = PALETTE[next % PALETTE.len()];
                next += 1;
                c
            });
            let w = s.width.max(1);
            // Bands and error bars first, under the series.
            if !s.y_bars.is_empty() && matches!(s.style, Style::Line | Style::Dashed) {
                let mut poly: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .zip(&s.y_bars)
                    .filter(|(p, b)| p.0.is_finite() && b.0.is_finite() && b.1.is_finite())
                    .map(|(p, b)| (clamp(p.0, xs), clamp(b.1, ys)))
                    .collect();
                let lower: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .zip(&s.y_bars)
                    .filter(|(p, b)| p.0.is_finite() && b.0.is_finite() && b.1.is_finite())
                    .map(|(p, b)| (clamp(p.0, xs), clamp(b.0, ys)))
                    .collect();
                poly.extend(lower.into_iter().rev());
                if poly.len() >= 3 {
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.18))))
                        .map_err(e)?;
                }
            } else {
                for (p, b) in s.points.iter().zip(&s.y_bars) {
                    if p.0.is_finite() && b.0.is_finite() && b.1.is_finite() && inside(*p, xs, ys) {
                        let seg = vec![(p.0, clamp(b.0, ys)), (p.0, clamp(b.1, ys))];
                        chart
                            .draw_series(std::iter::once(PathElement::new(
                                seg,
                                color.stroke_width(1),
                            )))
                            .map_err(e)?;
                    }
                }
            }
            for (p, b) in s.points.iter().zip(&s.x_bars) {
                if p.1.is_finite() && b.0.is_finite() && b.1.is_finite() && inside(*p, xs, ys) {
                    let seg = vec![(clamp(b.0, xs), p.1), (clamp(b.1, xs), p.1)];
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            seg,
                            color.stroke_width(1),
                        )))
                        .map_err(e)?;
                }
            }
            let (pieces, crossings) = clip_polyline(&s.points, xs, ys);
            let outside = s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && !inside(**p, xs, ys))
                .count();
            let style = color.stroke_width(w);
            match s.style {
                Style::Line | Style::LinePoints => {
                    for piece in &pieces {
                        chart
                            .draw_series(LineSeries::new(piece.iter().copied(), style))
                            .map_err(e)?;
                    }
                }
                Style::Dashed => {
                    for piece in &pieces {
                        chart
                            .draw_series(DashedLineSeries::new(piece.iter().copied(), 7, 5, style))
                            .map_err(e)?;
                    }
                }
                Style::Points => {}
            }
            if matches!(s.style, Style::Points | Style::LinePoints) {
                let size = 3 + w as i32;
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|p| p.0.is_finite() && p.1.is_finite() && inside(*p, xs, ys))
                    .collect();
                match s.marker {
                    Marker::Circle => chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, size, color.filled())))
                        .map_err(e)?,
                    Marker::Triangle => chart
                        .draw_series(
                            pts.iter()
                                .map(|p| TriangleMarker::new(*p, size + 2, color.filled())),
                        )
                        .map_err(e)?,
                    Marker::Square => chart
                        .draw_series(pts.iter().map(|p| {
                            EmptyElement::at(*p)
                                + Rectangle::new([(-size, -size), (size, size)], color.filled())
                        }))
                        .map_err(e)?,
                    Marker::Cross => chart
                        .draw_series(
                            pts.iter()
                                .map(|p| Cross::new(*p, size + 1, color.stroke_width(3))),
                        )
                        .map_err(e)?,
                };
            }
            if !crossings.is_empty() {
                chart
                    .draw_series(
                        crossings
                            .iter()
                            .map(|p| Cross::new(*p, 6, color.stroke_width(2))),
                    )
                    .map_err(e)?;
            }
            for (k, (p, l)) in s.points.iter().zip(&s.labels).enumerate() {
                if !l.is_empty() && p.0.is_finite() && p.1.is_finite() && inside(*p, xs, ys) {
                    // Alternate sides so that labels of close points do not overlap.
                    let at = if k % 2 == 0 {
                        (8, -15)
                    } else {
                        (-8 - 7 * l.len() as i32, 2)
                    };
                    chart
                        .draw_series(std::iter::once(
                            EmptyElement::at(*p)
                                + Text::new(
                                    l.clone(),
                                    at,
                                    ("sans-serif", 13).into_font().color(&color),
                                ),
                        ))
                        .map_err(e)?;
                }
            }
            let mut label = s.name.clone();
            if outside > 0 {
                label.push_str(&format!(" ({outside} pts outside, x = exit)"));
            }
            let marker = s.style;
            let shape = s.marker;
            {
                chart
                    .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                    .map_err(e)?
                    .label(label)
                    .legend(move |(x, y)| -> DynElement<'static, _, _> {
                        match marker {
                            Style::Points => match shape {
                                Marker::Triangle => {
                                    TriangleMarker::new((x + 9, y), 6, color.filled()).into_dyn()
                                }
                                Marker::Square => Rectangle::new(
                                    [(x + 5, y - 4), (x + 13, y + 4)],
                                    color.filled(),
                                )
                                .into_dyn(),
                                Marker::Cross => {
                                    Cross::new((x + 9, y), 5, color.stroke_width(3)).into_dyn()
                                }
                                Marker::Circle => {
                                    Circle::new((x + 9, y), 4, color.filled()).into_dyn()
                                }
                            },
                            _ => PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                                .into_dyn(),
                        }
                    });
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(self.legend.position())
            .draw()
            .map_err(e)?;
        Ok(())
    }
}

/// Renders with `draw` into `stem.png` and `stem.svg`, each to a temporary file then renamed.
fn save_both(stem: &Path, what: &impl Draw) -> Result<[PathBuf; 2]> {
    save_sized(stem, what, (900, 640))
}

fn save_sized(stem: &Path, what: &impl Draw, size: (u32, u32)) -> Result<[PathBuf; 2]> {
    // Append the extension (Path::with_extension would replace a dot in the stem: `paper.v2`).
    let with_ext = |ext: &str| {
        let mut s = stem.as_os_str().to_owned();
        s.push(ext);
        PathBuf::from(s)
    };
    let png = with_ext(".png");
    let svg = with_ext(".svg");
    let err = |p: &Path, e: String| Error::Plot {
        path: p.to_path_buf(),
        message: e,
    };
    let tmp = temp_path(&png, ".png");
    let res = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        what.draw(&root)?;
        root.present().map_err(|e| e.to_string())
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(&png, e));
    }
    commit(&tmp, &png)?;
    let tmp = temp_path(&svg, ".svg");
    let res = (|| {
        let root = SVGBackend::new(&tmp, size).into_drawing_area();
        what.draw(&root)?;
        root.present().map_err(|e| e.to_string())
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(&svg, e));
    }
    commit(&tmp, &svg)?;
    Ok([png, svg])
}

/// A grid of cells coloured by value, with a text in each cell (the calibration map).
#[derive(Debug, Clone)]
pub(crate) struct Heatmap {
    /// Panel title.
    pub title: String,
    /// Column labels (left to right).
    pub columns: Vec<String>,
    /// Row labels (top to bottom).
    pub rows: Vec<String>,
    /// values\[row\]\[column\] (NaN: no data, drawn grey).
    pub values: Vec<Vec<f64>>,
    /// text\[row\]\[column\] written in the cell.
    pub text: Vec<Vec<String>>,
    /// Value range of the colour scale (low = pale, high = dark).
    pub range: (f64, f64),
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
}

/// Writes the heat maps in a grid of `columns` panels per row (`stem.png`, `stem.svg`, each
/// panel `panel` pixels), atomically.
pub(crate) fn save_heatmaps(
    panels: &[Heatmap],
    columns: usize,
    panel: (u32, u32),
    stem: &Path,
) -> Result<[PathBuf; 2]> {
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    save_sized(
        stem,
        &Panels(panels, columns),
        (panel.0 * columns as u32, panel.1 * rows as u32),
    )
}

struct Panels<'a>(&'a [Heatmap], usize);

impl Draw for Panels<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), String> {
        draw_heatmaps(self.0, self.1, root)
    }
}

fn heat_color(t: f64) -> RGBColor {
    // White-yellow-green-blue ramp.
    let stops = [
        (255.0, 255.0, 217.0),
        (199.0, 233.0, 180.0),
        (65.0, 182.0, 196.0),
        (34.0, 94.0, 168.0),
        (8.0, 29.0, 88.0),
    ];
    let t = t.clamp(0.0, 1.0) * (stops.len() - 1) as f64;
    let i = (t.floor() as usize).min(stops.len() - 2);
    let f = t - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    let m = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

fn draw_heatmaps<DB: DrawingBackend>(
    panels: &[Heatmap],
    columns: usize,
    root: &DrawingArea<DB, Shift>,
) -> std::result::Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let rows = panels.len().div_ceil(columns.max(1)).max(1);
    let areas = root.split_evenly((rows, columns.max(1)));
    for (p, area) in panels.iter().zip(areas.iter()) {
        let (nc, nr) = (p.columns.len().max(1), p.rows.len().max(1));
        let cols = p.columns.clone();
        let rows = p.rows.clone();
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(110)
            .build_cartesian_2d(0.0..nc as f64, 0.0..nr as f64)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&p.x_label)
            .y_desc(&p.y_label)
            .x_labels(nc * 2 + 1)
            .y_labels(nr * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                if (x - i as f64 - 0.5).abs() < 1e-6 && i < cols.len() {
                    cols[i].clone()
                } else {
                    String::new()
                }
            })
            .y_label_formatter(&|y| {
                let i = y.floor() as usize;
                if (y - i as f64 - 0.5).abs() < 1e-6 && i < rows.len() {
                    rows[rows.len() - 1 - i].clone()
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(e)?;
        let span = (p.range.1 - p.range.0).max(1e-12);
        for (r, row) in p.values.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let y0 = (nr - 1 - r) as f64;
                let fill = if v.is_finite() {
                    heat_color((v - p.range.0) / span)
                } else {
                    RGBColor(200, 200, 200)
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(c as f64, y0), (c as f64 + 1.0, y0 + 1.0)],
                        fill.filled(),
                    )))
                    .map_err(e)?;
                let dark = v.is_finite() && (v - p.range.0) / span > 0.55;
                let text = p
                    .text
                    .get(r)
                    .and_then(|t| t.get(c))
                    .cloned()
                    .unwrap_or_default();
                if !text.is_empty() {
                    let style = ("sans-serif", 12)
                        .into_font()
                        .color(if dark { &WHITE } else { &BLACK })
                        .pos(plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Center,
                        ));
                    chart
                        .draw_series(std::iter::once(Text::new(
                            text,
                            (c as f64 + 0.5, y0 + 0.5),
                            style,
                        )))
                        .map_err(e)?;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polylines_are_clipped_at_the_frame_not_along_it() {
        let xs = (0.0, 10.0);
        let ys = (0.0, 10.0);
        // In, out through x = 10 at y = 5, back in through x = 10 at y = 8.
        let (pieces, crossings) =
            clip_polyline(&[(5.0, 5.0), (15.0, 5.0), (15.0, 8.0), (5.0, 8.0)], xs, ys);
        assert_eq!(pieces.len(), 2, "{pieces:?}");
        assert_eq!(pieces[0], vec![(5.0, 5.0), (10.0, 5.0)]);
        assert_eq!(pieces[1], vec![(10.0, 8.0), (5.0, 8.0)]);
        assert_eq!(crossings, vec![(10.0, 5.0), (10.0, 8.0)]);
        // Entirely outside: nothing drawn.
        let (pieces, _) = clip_polyline(&[(20.0, 5.0), (30.0, 5.0)], xs, ys);
        assert!(pieces.is_empty());
    }

    #[test]
    fn a_dot_in_the_stem_keeps_its_own_files() {
        let dir = std::env::temp_dir().join(format!("isnc-figure-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = Figure::new("t", "x", "y").with(Series::new(
            "s",
            vec![(0.0, 1.0), (1.0, 2.0)],
            Style::Line,
        ));
        let [png, svg] = f.save(&dir.join("paper.v2-rate")).unwrap();
        assert!(png.ends_with("paper.v2-rate.png") && svg.ends_with("paper.v2-rate.svg"));
        assert!(png.exists() && svg.exists());
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 2, "no temporary files left: {names:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
