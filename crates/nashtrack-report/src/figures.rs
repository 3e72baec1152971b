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
    pub file: String,
    pub why: String,
}

/// Something that can draw itself on any backend.
pub trait Figure {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }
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
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub dashed: bool,
    /// Points drawn as markers instead of a line.
    pub markers: bool,
    /// Shown in the legend.
    pub legend: bool,
}

impl Series {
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
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
    /// A line of text under the title (e.g. why a bound is missing).
    pub note: Option<String>,
    /// Put the legend in the lower right corner instead of the upper right.
    pub legend_low: bool,
}

/// Several panels side by side (or in a grid).
#[derive(Clone, Debug)]
pub struct Lines {
    pub panels: Vec<Panel>,
    pub grid: (usize, usize),
    pub size: (u32, u32),
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (if log { 1e-3 } else { 0.0 }, 1.0);
    }
    if log {
        (lo / 1.5, hi * 1.5)
    } else {
        let pad = ((hi - lo) * 0.05).max(1e-9);
        (lo - pad, hi + pad)
    }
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

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (x0, x1) = range(
        p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)),
        p.log_x,
    );
    let (y0, y1) = range(
        p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)),
        p.log_y,
    );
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
                .x_desc(p.x_label.as_str())
                .y_desc(p.y_label.as_str())
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(235, 235, 235))
                .x_label_formatter(&|v| short(*v))
                .y_label_formatter(&|v| short(*v))
                .draw()
                .map_err(e)?;
            for s in &p.series {
                let style = ShapeStyle::from(&s.colour).stroke_width(if s.dashed { 1 } else { 2 });
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(x, y)| {
                        x.is_finite()
                            && y.is_finite()
                            && (!p.log_y || *y > 0.0)
                            && (!p.log_x || *x > 0.0)
                    })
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
    match (p.log_x, p.log_y) {
        (false, false) => finish!(b.build_cartesian_2d(x0..x1, y0..y1)),
        (false, true) => finish!(b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())),
        (true, false) => finish!(b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)),
        (true, true) => finish!(b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())),
    }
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
    pub t: f64,
    pub robots: Vec<(f64, f64)>,
    pub intruders: Vec<(f64, f64)>,
    pub target: (f64, f64),
}

/// Fig. 2: one panel per frame.
#[derive(Clone, Debug)]
pub struct Positions {
    pub frames: Vec<Frame>,
}

impl Figure for Positions {
    fn size(&self) -> (u32, u32) {
        (1000, 820)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let all = self.frames.iter().flat_map(|f| {
            f.robots
                .iter()
                .chain(&f.intruders)
                .chain(std::iter::once(&f.target))
        });
        let pts: Vec<(f64, f64)> = all.copied().collect();
        let (x0, x1) = range(pts.iter().map(|p| p.0), false);
        let (y0, y1) = range(pts.iter().map(|p| p.1), false);
        let cols = 2;
        let rows = self.frames.len().div_ceil(cols).max(1);
        for (area, f) in root.split_evenly((rows, cols)).iter().zip(&self.frames) {
            let Frame {
                t,
                robots,
                intruders,
                target,
            } = f;
            let mut chart = ChartBuilder::on(area)
                .caption(format!("t = {t} s"), ("sans-serif", 18))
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
            let grey = RGBColor(90, 90, 90);
            let red = colour(1);
            chart
                .draw_series(robots.iter().map(|&p| Circle::new(p, 6, blue.filled())))
                .map_err(e)?
                .label("robots x_i")
                .legend(move |(x, y)| Circle::new((x + 8, y), 5, blue.filled()));
            chart
                .draw_series(intruders.iter().map(|&(x, y)| {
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
                    *target,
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
