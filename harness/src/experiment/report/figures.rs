//! Figures 1–4 as SVG and PNG (plotters), with 95% bootstrap intervals as error bars.
//!
//! Text needs a TrueType font (plotters' `ab_glyph` backend measures every label). None is bundled;
//! [`font`] looks, once per process, at `$CONSISTENCY_IL_FONT`, then at the usual DejaVu / Liberation
//! / FreeFont paths of Debian, Fedora and Arch (Debian: package `fonts-dejavu-core`). Without a font
//! the figures are still drawn (bars, lines, error bars, heat cells) but without axes or any text,
//! and the report says so. `CONSISTENCY_IL_FONT=none` forces that mode. Nothing here panics on missing fonts or odd data.

use super::stats::Summary;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Font files tried after `$CONSISTENCY_IL_FONT`, in order.
pub const FONT_CANDIDATES: [&str; 8] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/Library/Fonts/Arial.ttf",
];

/// The font registered for figure text, if one was found (`None`: figures without text).
pub fn font() -> Option<&'static Path> {
    static FONT: OnceLock<Option<PathBuf>> = OnceLock::new();
    FONT.get_or_init(|| {
        let from_env = std::env::var_os("CONSISTENCY_IL_FONT").map(PathBuf::from);
        if from_env.as_deref() == Some(Path::new("none")) {
            return None;
        }
        let candidates = from_env
            .into_iter()
            .chain(FONT_CANDIDATES.iter().map(PathBuf::from));
        for path in candidates {
            let Ok(bytes) = std::fs::read(&path) else {
                continue;
            };
            // plotters keeps fonts for the whole process; leak once (guarded by the OnceLock).
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Some(path);
            }
        }
        None
    })
    .as_deref()
}

/// Colour of the i-th series.
pub fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(110, 110, 110),
        RGBColor(230, 120, 20),
        RGBColor(120, 170, 220),
        RGBColor(60, 160, 80),
        RGBColor(30, 70, 180),
        RGBColor(180, 40, 120),
    ];
    C[i % C.len()]
}

/// A bar chart panel: one bar (with error bar) per category.
#[derive(Debug, Clone)]
pub struct Bars {
    /// Panel title.
    pub title: String,
    /// Category names.
    pub labels: Vec<String>,
    /// Colour index per category.
    pub colors: Vec<usize>,
    /// Success summary per category (fraction; drawn in percent).
    pub values: Vec<Option<Summary>>,
}

/// One line: name, colour index ([`color`]) and points `(x, success summary)`.
pub type Series = (String, usize, Vec<(f64, Summary)>);

/// A line chart panel: success vs a numeric x, one line per series.
#[derive(Debug, Clone)]
pub struct Lines {
    /// Panel title.
    pub title: String,
    /// X axis description.
    pub x_desc: String,
    /// Series, drawn in order.
    pub series: Vec<Series>,
}

/// A heat map panel: success per (column, row) cell.
#[derive(Debug, Clone)]
pub struct Heat {
    /// Panel title.
    pub title: String,
    /// X axis description.
    pub x_desc: String,
    /// Y axis description.
    pub y_desc: String,
    /// Column names.
    pub x_names: Vec<String>,
    /// Row names (bottom to top).
    pub y_names: Vec<String>,
    /// `cells[row][column]`.
    pub cells: Vec<Vec<Option<Summary>>>,
}

/// One panel of a figure.
#[derive(Debug, Clone)]
pub enum Panel {
    /// Bars.
    Bars(Bars),
    /// Lines.
    Lines(Lines),
    /// Heat map.
    Heat(Heat),
}

/// A figure: panels side by side.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem (`<stem>.svg`, `<stem>.png`).
    pub stem: String,
    /// Panels, left to right.
    pub panels: Vec<Panel>,
}

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

const PANEL_W: u32 = 560;
const H: u32 = 420;

impl Figure {
    /// Writes `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns the files written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, String> {
        let text = font().is_some();
        let size = (PANEL_W * self.panels.len().max(1) as u32, H);
        let svg = dir.join(format!("{}.svg", self.stem));
        let png = dir.join(format!("{}.png", self.stem));
        {
            let root = SVGBackend::new(&svg, size).into_drawing_area();
            self.draw(&root, text)?;
            root.present().map_err(s)?;
        }
        {
            let root = BitMapBackend::new(&png, size).into_drawing_area();
            self.draw(&root, text)?;
            root.present().map_err(s)?;
        }
        Ok(vec![svg, png])
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(s)?;
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for (panel, area) in self.panels.iter().zip(&areas) {
            match panel {
                Panel::Bars(b) => draw_bars(area, b, text)?,
                Panel::Lines(l) => draw_lines(area, l, text)?,
                Panel::Heat(h) => draw_heat(area, h, text)?,
            }
        }
        Ok(())
    }
}

fn builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    text: bool,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(12);
    if text {
        b.caption(title, ("sans-serif", 18))
            .x_label_area_size(45)
            .y_label_area_size(55);
    }
    b
}

fn pct(v: f64) -> f64 {
    100.0 * v
}

/// Draws a vertical error bar (stem from lo to hi, 10-pixel caps) at `x` into a chart whose y axis
/// is success in percent.
macro_rules! error_bar {
    ($chart:expr, $x:expr, $v:expr, $color:expr) => {{
        let style = ShapeStyle::from($color).stroke_width(2);
        let (lo, hi) = (pct($v.lo), pct($v.hi));
        $chart
            .draw_series(std::iter::once(PathElement::new(
                vec![($x.clone(), lo), ($x.clone(), hi)],
                style,
            )))
            .map_err(s)?;
        for y in [lo, hi] {
            let cap =
                EmptyElement::at(($x.clone(), y)) + PathElement::new(vec![(-5, 0), (5, 0)], style);
            $chart.draw_series(std::iter::once(cap)).map_err(s)?;
        }
    }};
}

fn draw_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    b: &Bars,
    text: bool,
) -> Result<(), String> {
    let n = b.labels.len().max(1) as i32;
    let mut chart = builder(area, &b.title, text)
        .build_cartesian_2d((0..n - 1).into_segmented(), 0.0..105.0)
        .map_err(s)?;
    if text {
        let labels = b.labels.clone();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(b.labels.len() + 1)
            .x_label_formatter(&move |v| match v {
                SegmentValue::CenterOf(i) => labels.get(*i as usize).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .y_desc("Success (%)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(s)?;
    }
    for (i, v) in b.values.iter().enumerate() {
        let Some(v) = v else { continue };
        let c = color(b.colors.get(i).copied().unwrap_or(i));
        let i = i as i32;
        let mut bar = Rectangle::new(
            [
                (SegmentValue::Exact(i), 0.0),
                (SegmentValue::Exact(i + 1), pct(v.mean)),
            ],
            c.filled(),
        );
        bar.set_margin(0, 0, 8, 8);
        chart.draw_series(std::iter::once(bar)).map_err(s)?;
        let x = SegmentValue::CenterOf(i);
        error_bar!(chart, x, v, BLACK);
    }
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    l: &Lines,
    text: bool,
) -> Result<(), String> {
    let xs: Vec<f64> = l
        .series
        .iter()
        .flat_map(|(_, _, p)| p.iter().map(|(x, _)| *x))
        .collect();
    let (mut x0, mut x1) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !x0.is_finite() || !x1.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    let pad = ((x1 - x0) * 0.08).max(0.05);
    let mut chart = builder(area, &l.title, text)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..105.0)
        .map_err(s)?;
    if text {
        chart
            .configure_mesh()
            .x_desc(l.x_desc.as_str())
            .y_desc("Success (%)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(s)?;
    }
    for (name, ci, points) in &l.series {
        let c = color(*ci);
        let style = ShapeStyle::from(c).stroke_width(2);
        let series = chart
            .draw_series(LineSeries::new(
                points.iter().map(|(x, v)| (*x, pct(v.mean))),
                style,
            ))
            .map_err(s)?;
        if text {
            series
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
        chart
            .draw_series(
                points
                    .iter()
                    .map(|(x, v)| Circle::new((*x, pct(v.mean)), 4, c.filled())),
            )
            .map_err(s)?;
        for (x, v) in points {
            error_bar!(chart, *x, v, c);
        }
    }
    if text && !l.series.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(s)?;
    }
    Ok(())
}

fn heat_color(v: f64) -> RGBColor {
    let t = v.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(lerp(247.0, 8.0), lerp(251.0, 48.0), lerp(255.0, 107.0))
}

fn draw_heat<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    h: &Heat,
    text: bool,
) -> Result<(), String> {
    let nx = h.x_names.len().max(1) as i32;
    let ny = h.y_names.len().max(1) as i32;
    let mut chart = builder(area, &h.title, text)
        .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
        .map_err(s)?;
    if text {
        let (xn, yn) = (h.x_names.clone(), h.y_names.clone());
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(h.x_names.len() + 1)
            .y_labels(h.y_names.len() + 1)
            .x_label_formatter(&move |v| match v {
                SegmentValue::CenterOf(i) => xn.get(*i as usize).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .y_label_formatter(&move |v| match v {
                SegmentValue::CenterOf(i) => yn.get(*i as usize).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .x_desc(h.x_desc.as_str())
            .y_desc(h.y_desc.as_str())
            .draw()
            .map_err(s)?;
    }
    for (row, cells) in h.cells.iter().enumerate() {
        for (col, cell) in cells.iter().enumerate() {
            let (c, r) = (col as i32, row as i32);
            let corners = [
                (SegmentValue::Exact(c), SegmentValue::Exact(r)),
                (SegmentValue::Exact(c + 1), SegmentValue::Exact(r + 1)),
            ];
            let fill = match cell {
                Some(v) => heat_color(v.mean).filled(),
                None => RGBColor(225, 225, 225).filled(),
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(corners.clone(), fill)))
                .map_err(s)?;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    corners,
                    ShapeStyle::from(WHITE).stroke_width(2),
                )))
                .map_err(s)?;
            if let (true, Some(v)) = (text, cell) {
                let ink = if v.mean > 0.5 { WHITE } else { BLACK };
                let anchor = Pos::new(HPos::Center, VPos::Center);
                let big = TextStyle::from(("sans-serif", 17).into_font())
                    .color(&ink)
                    .pos(anchor);
                let small = TextStyle::from(("sans-serif", 12).into_font())
                    .color(&ink)
                    .pos(anchor);
                let at = (SegmentValue::CenterOf(c), SegmentValue::CenterOf(r));
                let label = EmptyElement::at(at)
                    + Text::new(format!("{:.0}%", pct(v.mean)), (0, -9), big)
                    + Text::new(
                        format!("[{:.0}, {:.0}] n={}", pct(v.lo), pct(v.hi), v.n),
                        (0, 10),
                        small,
                    );
                chart.draw_series(std::iter::once(label)).map_err(s)?;
            }
        }
    }
    Ok(())
}
