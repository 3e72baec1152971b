//! Drawing: every figure is drawn once, generically over the plotters
//! backend, and written both as SVG and as PNG.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

/// Font bytes for the PNG backend (the SVG backend writes text as text).
/// DejaVu Sans, under the Bitstream Vera / DejaVu licence (assets/).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the font once; plotters keeps a global registry.
pub fn init_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {file}: {why}")]
pub struct DrawError {
    /// The file.
    pub file: String,
    /// What went wrong.
    pub why: String,
}

/// Something that can draw itself on any backend.
pub trait Figure {
    /// Width and height in pixels.
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }
    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Writes `stem.svg` and `stem.png`; returns both paths.
pub fn render(fig: &impl Figure, stem: &Path) -> Result<[PathBuf; 2], DrawError> {
    init_fonts();
    let svg = stem.with_extension("svg");
    let png = stem.with_extension("png");
    let err = |p: &Path, why: String| DrawError {
        file: p.display().to_string(),
        why,
    };
    {
        let root = SVGBackend::new(&svg, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&svg, e.to_string()))?;
        fig.draw(&root).map_err(|e| err(&svg, e))?;
        root.present().map_err(|e| err(&svg, e.to_string()))?;
    }
    {
        let root = BitMapBackend::new(&png, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&png, e.to_string()))?;
        fig.draw(&root).map_err(|e| err(&png, e))?;
        root.present().map_err(|e| err(&png, e.to_string()))?;
    }
    Ok([svg, png])
}

/// A colour per series, distinguishable and in a fixed order.
pub fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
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
    ];
    C[i % C.len()]
}

/// A named line.
#[derive(Clone, Debug)]
pub struct Series {
    /// The legend's name.
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// The colour.
    pub colour: RGBColor,
    /// Drawn dashed.
    pub dashed: bool,
    /// Points drawn as markers instead of a line.
    pub markers: bool,
    /// Shown in the legend.
    pub legend: bool,
}

impl Series {
    /// A solid line in the legend.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, colour: RGBColor) -> Self {
        Series {
            name: name.into(),
            points,
            colour,
            dashed: false,
            markers: false,
            legend: true,
        }
    }
}

/// One panel of lines.
#[derive(Clone, Debug)]
pub struct Panel {
    /// The panel's title.
    pub title: String,
    /// The x axis's label.
    pub x_label: String,
    /// The y axis's label.
    pub y_label: String,
    /// A logarithmic x axis (drawn linear when it spans less than a decade).
    pub log_x: bool,
    /// A logarithmic y axis (likewise).
    pub log_y: bool,
    /// The lines.
    pub series: Vec<Series>,
    /// A line of text under the title (e.g. why a bound is missing).
    pub note: Option<String>,
    /// Put the legend in the lower right corner instead of the upper right.
    pub legend_low: bool,
}

/// Several panels side by side (or in a grid).
#[derive(Clone, Debug)]
pub struct Lines {
    /// The panels.
    pub panels: Vec<Panel>,
    /// Rows and columns of panels.
    pub grid: (usize, usize),
    /// Width and height in pixels.
    pub size: (u32, u32),
}

/// The widest linear axis drawn: plotters computes `hi - lo`, which must
/// stay finite; values beyond it are drawn on its edge.
const LINEAR_MAX: f64 = f64::MAX / 4.0;

/// Where `v` sits on an axis: itself on a linear one; on a logarithmic
/// one its `log10`, for positive finite values only (others are not
/// drawn). A log axis is drawn as a linear axis over `log10` values and
/// labelled with the powers ([`log_label`]), so that it spans anything
/// from the smallest subnormal (`log10` = -323.3) to `f64::MAX` (308.3)
/// with every point at its own height: plotters' own log scale raised
/// powers of ten that underflow, and left the lower decades of a wide
/// axis unlabelled.
fn axis_value(v: f64, log: bool) -> Option<f64> {
    match log {
        false => v.is_finite().then_some(v),
        true => (v.is_finite() && v > 0.0).then(|| v.log10()),
    }
}

/// The axis range over `values` (the drawable ones, [`axis_value`], on
/// the axis's own scale), padded: finite, `lo < hi` and `hi - lo` finite,
/// for any values at all (see [`LINEAR_MAX`]).
fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter_map(|v| axis_value(v, log)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (if log { -3.0 } else { 0.0 }, 1.0);
    }
    let edge = |v: f64| v.clamp(-LINEAR_MAX, LINEAR_MAX);
    let (lo, hi) = (edge(lo), edge(hi));
    // Halves first: `hi - lo` itself may overflow.
    let span = (hi / 2.0 - lo / 2.0) * 2.0;
    // A log axis is padded by at least a sixth of a decade (a factor 1.5).
    let least = if log { 0.176 } else { 0.0 };
    let pad = (span * 0.05)
        .max(lo.abs().max(hi.abs()) * 1e-9)
        .max(1e-9)
        .max(least);
    ((lo - pad).max(-LINEAR_MAX), (hi + pad).min(LINEAR_MAX))
}

/// `v` on an axis over `lo..hi`: inside it, or on its nearer edge.
fn on_axis(v: f64, (lo, hi): (f64, f64)) -> f64 {
    v.clamp(lo, hi)
}

/// Tick labels without trailing zeros: 0.025, 1, 1e-4.
fn short(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The label of a log axis's key point at `log10` value `e`: a whole
/// power of ten as `1e-150` (or `0.001` .. `10000` in plain figures),
/// else the value itself (`3.162`), so labels never overflow to `inf`.
fn log_label(e: f64) -> String {
    let n = e.round();
    if (e - n).abs() < 1e-9 {
        match n as i32 {
            n @ -3..=4 => short(10f64.powi(n)),
            n => format!("1e{n}"),
        }
    } else {
        short(10f64.powf(e))
    }
}

/// Whether a log axis over these values would span a decade: one that
/// spans less is left nearly unlabelled and is drawn linear instead.
fn spans_a_decade(values: impl Iterator<Item = f64>) -> bool {
    let (lo, hi) = range(values, true);
    hi - lo >= 20f64.log10()
}

/// Key points for an axis over `lo..hi`: on a log axis spanning two
/// decades or more, few enough that plotters' steps are whole decades.
fn labels((lo, hi): (f64, f64), log: bool) -> usize {
    match log {
        true if hi - lo >= 2.0 => ((hi - lo) as usize + 1).clamp(2, 16),
        true => 16,
        false => 10,
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let xs = || p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0));
    let ys = || p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1));
    let mut p = p.clone();
    p.log_x &= spans_a_decade(xs());
    p.log_y &= spans_a_decade(ys());
    let p = &p;
    let (x0, x1) = range(xs(), p.log_x);
    let (y0, y1) = range(ys(), p.log_y);
    let area = match &p.note {
        Some(note) => {
            let (top, rest) = area.split_vertically(22);
            top.draw(&Text::new(
                note.clone(),
                (60, 4),
                ("sans-serif", 14).into_font().color(&RGBColor(150, 30, 30)),
            ))
            .map_err(e)?;
            rest
        }
        None => area.clone(),
    };
    let mut b = ChartBuilder::on(&area);
    b.caption(&p.title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(42)
        .y_label_area_size(72);
    macro_rules! finish {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(e)?;
            chart
                .configure_mesh()
                // Enough key points that a log axis spanning less than a
                // decade still gets labels.
                .x_labels(labels((x0, x1), p.log_x))
                .y_labels(labels((y0, y1), p.log_y))
                .x_desc(p.x_label.as_str())
                .y_desc(p.y_label.as_str())
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(235, 235, 235))
                .x_label_formatter(&|v| if p.log_x { log_label(*v) } else { short(*v) })
                .y_label_formatter(&|v| if p.log_y { log_label(*v) } else { short(*v) })
                .draw()
                .map_err(e)?;
            for s in &p.series {
                let style = ShapeStyle::from(&s.colour).stroke_width(if s.dashed { 1 } else { 2 });
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .filter_map(|&(x, y)| Some((axis_value(x, p.log_x)?, axis_value(y, p.log_y)?)))
                    .map(|(x, y)| (on_axis(x, (x0, x1)), on_axis(y, (y0, y1))))
                    .collect();
                let anno = if s.markers {
                    chart
                        .draw_series(pts.iter().map(|&q| Circle::new(q, 4, style.filled())))
                        .map_err(e)?
                } else if s.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                        .map_err(e)?
                } else {
                    chart.draw_series(LineSeries::new(pts, style)).map_err(e)?
                };
                if s.legend {
                    let c = s.colour;
                    anno.label(s.name.as_str()).legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 18, y)],
                            ShapeStyle::from(&c).stroke_width(2),
                        )
                    });
                }
            }
            if p.series.iter().any(|s| s.legend) {
                chart
                    .configure_series_labels()
                    .label_font(("sans-serif", 13))
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .position(if p.legend_low {
                        SeriesLabelPosition::LowerRight
                    } else {
                        SeriesLabelPosition::UpperRight
                    })
                    .draw()
                    .map_err(e)?;
            }
        }};
    }
    finish!(b.build_cartesian_2d(x0..x1, y0..y1));
    Ok(())
}

impl Figure for Lines {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let areas = root.split_evenly(self.grid);
        for (area, p) in areas.iter().zip(&self.panels) {
            draw_panel(area, p)?;
        }
        Ok(())
    }
}

/// Robots, intruders and the target in the plane at one instant.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The instant.
    pub t: f64,
    /// Each robot's own strategy `x^i_i` as it reports it.
    pub robots: Vec<(f64, f64)>,
    /// Each robot's equilibrium position `x*_i(t)`: where it should be.
    pub equilibrium: Vec<(f64, f64)>,
    /// Each robot's recent positions, oldest first (its trail).
    pub trails: Vec<Vec<(f64, f64)>>,
    /// The intruders' positions.
    pub intruders: Vec<(f64, f64)>,
    /// The target's position.
    pub target: (f64, f64),
}

/// Fig. 2: one panel per frame.
#[derive(Clone, Debug)]
pub struct Positions {
    /// The panels, in time order.
    pub frames: Vec<Frame>,
    /// How long the trails are, for the legend.
    pub trail_seconds: f64,
}

impl Figure for Positions {
    fn size(&self) -> (u32, u32) {
        (1100, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let pts: Vec<(f64, f64)> = self
            .frames
            .iter()
            .flat_map(|f| {
                f.robots
                    .iter()
                    .chain(&f.intruders)
                    .chain(&f.equilibrium)
                    .chain(f.trails.iter().flatten())
                    .chain(std::iter::once(&f.target))
                    .copied()
                    .collect::<Vec<_>>()
            })
            .collect();
        let (x0, x1) = range(pts.iter().map(|p| p.0), false);
        let (y0, y1) = range(pts.iter().map(|p| p.1), false);
        let cols = 2;
        let rows = self.frames.len().div_ceil(cols).max(1);
        for (area, f) in root.split_evenly((rows, cols)).iter().zip(&self.frames) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("t = {} s", f.t), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(e)?;
            chart
                .configure_mesh()
                .x_desc("first coordinate")
                .y_desc("second coordinate")
                .label_style(("sans-serif", 12))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(e)?;
            let blue = colour(0);
            let green = colour(2);
            let grey = RGBColor(90, 90, 90);
            let red = colour(1);
            let light = RGBColor(120, 170, 220);
            let trail = format!("trails (last {} s)", self.trail_seconds);
            for (n, tr) in f.trails.iter().enumerate() {
                let a = chart
                    .draw_series(LineSeries::new(tr.iter().copied(), light.stroke_width(2)))
                    .map_err(e)?;
                if n == 0 {
                    a.label(trail.as_str()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], light.stroke_width(2))
                    });
                }
            }
            // From each robot to where it should be: the lag.
            chart
                .draw_series(
                    f.robots
                        .iter()
                        .zip(&f.equilibrium)
                        .map(|(&r, &q)| PathElement::new(vec![r, q], green.stroke_width(1))),
                )
                .map_err(e)?;
            chart
                .draw_series(f.robots.iter().map(|&p| Circle::new(p, 6, blue.filled())))
                .map_err(e)?
                .label("robots x^i_i")
                .legend(move |(x, y)| Circle::new((x + 8, y), 5, blue.filled()));
            chart
                .draw_series(
                    f.equilibrium
                        .iter()
                        .map(|&p| Cross::new(p, 7, green.stroke_width(3))),
                )
                .map_err(e)?
                .label("equilibrium x*_i(t)")
                .legend(move |(x, y)| Cross::new((x + 8, y), 5, green.stroke_width(3)));
            chart
                .draw_series(f.intruders.iter().map(|&(x, y)| {
                    Rectangle::new(
                        [(x - 0.45, y - 0.45), (x + 0.45, y + 0.45)],
                        grey.stroke_width(2),
                    )
                }))
                .map_err(e)?
                .label("intruders p_i")
                .legend(move |(x, y)| {
                    Rectangle::new([(x + 3, y - 5), (x + 13, y + 5)], grey.stroke_width(2))
                });
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    f.target,
                    9,
                    red.filled(),
                )))
                .map_err(e)?
                .label("target b_t")
                .legend(move |(x, y)| TriangleMarker::new((x + 8, y), 6, red.filled()));
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 12))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(e)?;
        }
        Ok(())
    }
}

/// One panel of a heat map: a value per (column, row) cell.
#[derive(Clone, Debug)]
pub struct HeatPanel {
    /// The panel's title.
    pub title: String,
    /// The x axis's label.
    pub x_label: String,
    /// The y axis's label.
    pub y_label: String,
    /// Column and row labels (left to right, bottom to top).
    pub columns: Vec<String>,
    /// The rows' labels.
    pub rows: Vec<String>,
    /// `values[row][column]`; `NaN` for a cell with no value (drawn grey).
    pub values: Vec<Vec<f64>>,
    /// Cells outlined in black (`outlined[row][column]`).
    pub outlined: Vec<Vec<bool>>,
    /// A cell marked with a star and a note (e.g. the printed settings).
    pub marked: Option<(usize, usize, String)>,
}

/// Heat maps on a shared logarithmic colour scale, with the values
/// printed in the cells.
#[derive(Clone, Debug)]
pub struct HeatMap {
    /// The panels, left to right.
    pub panels: Vec<HeatPanel>,
    /// What the colour means (for the scale).
    pub scale_label: String,
    /// A line under the panels: what the outline means.
    pub caption: String,
}

/// A perceptually ordered colour for `f` in [0, 1] (viridis, piecewise).
pub fn viridis(f: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let f = f.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (f.floor() as usize).min(STOPS.len() - 2);
    let u = f - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * u).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A value in three significant digits, short.
pub fn short_value(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-2..1e4).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

impl Figure for HeatMap {
    fn size(&self) -> (u32, u32) {
        (700 * self.panels.len() as u32 + 120, 640)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let logs: Vec<f64> = self
            .panels
            .iter()
            .flat_map(|p| p.values.iter().flatten())
            .filter(|v| v.is_finite() && **v > 0.0)
            .map(|v| v.log10())
            .collect();
        let lo = logs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        };
        let frac = |v: f64| (v.log10() - lo) / (hi - lo);
        let (main, bottom) = root.split_vertically(root.dim_in_pixel().1 - 40);
        bottom
            .draw(&Text::new(
                self.caption.clone(),
                (20, 10),
                ("sans-serif", 14).into_font(),
            ))
            .map_err(e)?;
        let width = main.dim_in_pixel().0;
        let (maps, scale) = main.split_horizontally(width - 120);
        let areas = maps.split_evenly((1, self.panels.len()));
        for (area, p) in areas.iter().zip(&self.panels) {
            let nx = p.columns.len();
            let ny = p.rows.len();
            let mut chart = ChartBuilder::on(area)
                .caption(&p.title, ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(44)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
                .map_err(e)?;
            let (cols, rows) = (p.columns.clone(), p.rows.clone());
            chart
                .configure_mesh()
                .disable_mesh()
                .x_labels(nx * 2 + 1)
                .y_labels(ny * 2 + 1)
                .x_label_formatter(&|v| {
                    let i = v.floor() as usize;
                    match (v.fract() - 0.5).abs() < 1e-6 && i < cols.len() {
                        true => cols[i].clone(),
                        false => String::new(),
                    }
                })
                .y_label_formatter(&|v| {
                    let i = v.floor() as usize;
                    match (v.fract() - 0.5).abs() < 1e-6 && i < rows.len() {
                        true => rows[i].clone(),
                        false => String::new(),
                    }
                })
                .x_desc(p.x_label.as_str())
                .y_desc(p.y_label.as_str())
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .draw()
                .map_err(e)?;
            for (r, row) in p.values.iter().enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    let (x, y) = (c as f64, r as f64);
                    let fill = if v.is_finite() && v > 0.0 {
                        viridis(frac(v))
                    } else {
                        RGBColor(200, 200, 200)
                    };
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x, y), (x + 1.0, y + 1.0)],
                            fill.filled(),
                        )))
                        .map_err(e)?;
                    let dark = v.is_finite() && v > 0.0 && frac(v) < 0.6;
                    let ink = if dark { WHITE } else { BLACK };
                    chart
                        .draw_series(std::iter::once(Text::new(
                            short_value(v),
                            (x + 0.12, y + 0.62),
                            ("sans-serif", 12).into_font().color(&ink),
                        )))
                        .map_err(e)?;
                    if p.outlined.get(r).and_then(|o| o.get(c)) == Some(&true) {
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [(x + 0.03, y + 0.03), (x + 0.97, y + 0.97)],
                                BLACK.stroke_width(3),
                            )))
                            .map_err(e)?;
                    }
                }
            }
            if let Some((c, r, note)) = &p.marked {
                let (x, y) = (*c as f64 + 0.8, *r as f64 + 0.25);
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x, y),
                        7,
                        RGBColor(230, 20, 20).filled(),
                    )))
                    .map_err(e)?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        note.clone(),
                        (*c as f64 + 0.05, *r as f64 + 0.08),
                        ("sans-serif", 11).into_font().color(&RGBColor(200, 0, 0)),
                    )))
                    .map_err(e)?;
            }
        }
        draw_scale(&scale, lo, hi, &self.scale_label)
    }
}

/// The colour scale of a heat map: `lo..hi` in log10.
fn draw_scale<DB: DrawingBackend>(
    scale: &DrawingArea<DB, Shift>,
    lo: f64,
    hi: f64,
    label: &str,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut bar = ChartBuilder::on(scale)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(50)
        .y_label_area_size(0)
        .right_y_label_area_size(40)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(e)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&|v| {
            // Two significant digits: the scale is logarithmic.
            let x = 10f64.powf(*v);
            let mag = 10f64.powf(x.log10().floor() - 1.0);
            short_value((x / mag).round() * mag)
        })
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(e)?;
    let steps = 60;
    for i in 0..steps {
        let a = lo + (hi - lo) * i as f64 / steps as f64;
        let b = lo + (hi - lo) * (i + 1) as f64 / steps as f64;
        bar.draw_series(std::iter::once(Rectangle::new(
            [(0.0, a), (1.0, b)],
            viridis(i as f64 / (steps - 1) as f64).filled(),
        )))
        .map_err(e)?;
    }
    scale
        .draw(&Text::new(
            label.to_string(),
            (0, 12),
            ("sans-serif", 12).into_font(),
        ))
        .map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any f64 at all: every bit pattern, and the edges drawn often.
    fn any_f64() -> impl proptest::strategy::Strategy<Value = f64> {
        use proptest::prelude::*;
        prop_oneof![
            proptest::num::u64::ANY.prop_map(f64::from_bits),
            proptest::sample::select(vec![
                0.0,
                -0.0,
                f64::MIN_POSITIVE,
                5e-324,
                1e-310,
                f64::MAX,
                -f64::MAX,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NAN,
                1e-160,
                1e160,
                1.0,
            ]),
        ]
    }

    /// Draws one panel of these points, as `nashtrack plot` does, to SVG.
    fn draw(points: Vec<(f64, f64)>, log_x: bool, log_y: bool) -> Result<(), String> {
        init_fonts();
        let fig = Lines {
            panels: vec![Panel {
                title: "t".into(),
                x_label: "x".into(),
                y_label: "y".into(),
                log_x,
                log_y,
                series: vec![Series::line("a", points, colour(0))],
                note: None,
                legend_low: false,
            }],
            grid: (1, 1),
            size: (300, 200),
        };
        let mut svg = String::new();
        let root = SVGBackend::with_string(&mut svg, fig.size()).into_drawing_area();
        fig.draw(&root)?;
        root.present().map_err(|e| e.to_string())
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]
        /// Every axis range is one plotters can divide up, over any values
        /// (every finite range, subnormals, NaN, infinities): finite,
        /// increasing, `hi - lo` finite and, on a log axis, positive with
        /// `hi / lo` finite; and a panel of such points is drawn (a range
        /// plotters could not divide up made it loop for ever).
        #[test]
        fn any_values_give_a_drawable_axis_and_are_drawn(
            points in proptest::collection::vec((any_f64(), any_f64()), 0..6),
            log_x in proptest::bool::ANY,
            log_y in proptest::bool::ANY,
        ) {
            for log in [false, true] {
                for (lo, hi) in [
                    range(points.iter().map(|p| p.0), log),
                    range(points.iter().map(|p| p.1), log),
                ] {
                    proptest::prop_assert!(lo.is_finite() && hi.is_finite() && lo < hi, "{lo} {hi}");
                    proptest::prop_assert!((hi - lo).is_finite(), "{lo} {hi}");
                }
                // Every drawable point at its own place: on a log axis
                // nothing is clamped (the whole f64 range fits), on a
                // linear one only what lies beyond LINEAR_MAX.
                for vs in [points.iter().map(|p| p.0).collect::<Vec<_>>(), points.iter().map(|p| p.1).collect()] {
                    let (lo, hi) = range(vs.iter().copied(), log);
                    for v in vs.iter().filter_map(|&v| axis_value(v, log)) {
                        if log || v.abs() <= LINEAR_MAX {
                            proptest::prop_assert!(lo <= v && v <= hi, "{v} outside {lo}..{hi}");
                        }
                    }
                }
            }
            proptest::prop_assert_eq!(draw(points, log_x, log_y), Ok(()));
        }
    }

    /// A log axis's labels are its powers of ten, never `inf` or `0`,
    /// over the whole range of f64 and beyond its padding.
    #[test]
    fn log_labels_are_powers_of_ten() {
        assert_eq!(log_label(-150.0), "1e-150");
        assert_eq!(log_label(-3.0), "0.001");
        assert_eq!(log_label(0.0), "1");
        assert_eq!(log_label(4.0), "10000");
        assert_eq!(log_label(5.0), "1e5");
        assert_eq!(log_label(310.0), "1e310");
        assert_eq!(log_label(-330.0), "1e-330");
        assert_eq!(log_label(0.5), "3.1623");
        // A curve over 1e-160..1e160 is labelled in whole decades: few
        // enough key points that plotters' step is a decade or more.
        let r = range([1e-160, 1e160].into_iter(), true);
        assert!(r.0 <= -160.0 && r.1 >= 160.0, "{r:?}");
        assert!(labels(r, true) <= 16);
        assert_eq!(labels((-0.2, 1.2), true), 16);
    }

    /// The curves of the report: 1e-160..1e160, and one holding a
    /// subnormal, on a log axis.
    #[test]
    fn curves_over_the_whole_range_are_drawn() {
        let wide: Vec<(f64, f64)> = (0..50)
            .map(|k| (k as f64, 10f64.powf(-160.0 + k as f64 * 320.0 / 49.0)))
            .collect();
        assert_eq!(draw(wide, false, true), Ok(()));
        let sub = vec![(0.0, 1.0), (1.0, 5e-324), (2.0, 0.5), (3.0, 1e-310)];
        assert_eq!(draw(sub, false, true), Ok(()));
    }
}
