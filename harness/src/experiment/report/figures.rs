//! Figures 1–4 and the label-quality figure as SVG and PNG (plotters), with 95% bootstrap intervals
//! as error bars.
//!
//! Layout rules (issue 12): every x axis is categorical (demo counts, probabilities, noise levels,
//! methods), so no axis shows 1.0 … 10.0 for counts; series at one category are offset side by side
//! so none hides another; the legend is drawn below the panels, outside the data; the paper's
//! published values are hollow markers in the series' colour; heat maps have a colour bar and
//! label empty cells.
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

/// Colour of the i-th series: twelve hues, then the same hues lighter, darker and a little lighter
/// (i / 12 picks the shade), so a figure's arms can take distinct hues and a second noise semantics
/// of an arm its hue lighter (+12).
pub fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 12] = [
        RGBColor(110, 110, 110),
        RGBColor(230, 120, 20),
        RGBColor(120, 170, 220),
        RGBColor(60, 160, 80),
        RGBColor(30, 70, 180),
        RGBColor(180, 40, 120),
        RGBColor(200, 30, 30),
        RGBColor(140, 86, 60),
        RGBColor(150, 150, 20),
        RGBColor(20, 160, 160),
        RGBColor(120, 80, 190),
        RGBColor(30, 30, 30),
    ];
    let RGBColor(r, g, b) = C[i % C.len()];
    let shade = |v: u8, f: f64| -> u8 {
        if f < 1.0 {
            (f64::from(v) * f).round() as u8
        } else {
            (f64::from(v) + (255.0 - f64::from(v)) * (f - 1.0)).round() as u8
        }
    };
    let f = match (i / C.len()) % 4 {
        0 => 1.0,
        1 => 1.45,
        2 => 0.6,
        _ => 1.25,
    };
    RGBColor(shade(r, f), shade(g, f), shade(b, f))
}

/// How a categorical panel draws its series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Bars side by side within each category.
    Bars,
    /// Markers joined by lines across categories, offset side by side.
    Lines,
}

/// One series of a categorical panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend name (as in the tables).
    pub name: String,
    /// Colour index ([`color`]).
    pub color: usize,
    /// Value per category (`None`: no runs).
    pub values: Vec<Option<Summary>>,
    /// The paper's published value per category (hollow markers), same length or empty.
    pub paper: Vec<Option<f64>>,
}

/// A panel with categorical x: success (or another quantity) per category and series.
#[derive(Debug, Clone)]
pub struct Cats {
    /// Panel title.
    pub title: String,
    /// X axis description.
    pub x_desc: String,
    /// Y axis description.
    pub y_desc: String,
    /// Whether values are fractions drawn in percent (0–100 axis); otherwise the axis spans the data.
    pub percent: bool,
    /// Category names, left to right.
    pub x_names: Vec<String>,
    /// Series, drawn in order and offset in that order.
    pub series: Vec<Series>,
    /// Bars or lines.
    pub style: Style,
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
    /// The paper's value per cell (shown under ours), same shape or empty.
    pub paper: Vec<Vec<Option<f64>>>,
}

/// One panel of a figure.
#[derive(Debug, Clone)]
pub enum Panel {
    /// Categorical bars or lines.
    Cats(Cats),
    /// Heat map.
    Heat(Heat),
}

/// A figure: panels side by side, one legend below them.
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

const PANEL_W: u32 = 620;
const H: u32 = 440;
const LEGEND_ROW: u32 = 22;

impl Figure {
    /// The legend entries: every series name once, in first-seen order, then "paper" if any
    /// panel has published values.
    fn legend(&self) -> (Vec<(String, usize)>, bool) {
        let mut out: Vec<(String, usize)> = Vec::new();
        let mut paper = false;
        for p in &self.panels {
            match p {
                Panel::Cats(c) => {
                    for s in &c.series {
                        if !out.iter().any(|(n, _)| *n == s.name) {
                            out.push((s.name.clone(), s.color));
                        }
                        paper |= s.paper.iter().any(Option::is_some);
                    }
                }
                // A heat map writes the paper's value into its cell: no legend entry.
                Panel::Heat(_) => {}
            }
        }
        (out, paper)
    }

    fn legend_rows(&self) -> u32 {
        let legend = self.legend();
        let n = legend.0.len() as u32 + u32::from(legend.1);
        n.div_ceil(legend_columns(&legend, self.width()) as u32)
    }

    fn width(&self) -> u32 {
        PANEL_W * self.panels.len().max(1) as u32
    }

    /// Writes `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns the files written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, String> {
        let text = font().is_some();
        let legend_h = if text {
            LEGEND_ROW * self.legend_rows() + 10
        } else {
            0
        };
        let size = (self.width(), H + legend_h);
        let svg = dir.join(format!("{}.svg", self.stem));
        let png = dir.join(format!("{}.png", self.stem));
        {
            let root = SVGBackend::new(&svg, size).into_drawing_area();
            self.draw(&root, text, legend_h)?;
            root.present().map_err(s)?;
        }
        {
            let root = BitMapBackend::new(&png, size).into_drawing_area();
            self.draw(&root, text, legend_h)?;
            root.present().map_err(s)?;
        }
        Ok(vec![svg, png])
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
        legend_h: u32,
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(s)?;
        let (top, bottom) = root.split_vertically(H);
        let areas = top.split_evenly((1, self.panels.len().max(1)));
        for (panel, area) in self.panels.iter().zip(&areas) {
            match panel {
                Panel::Cats(c) => draw_cats(area, c, text)?,
                Panel::Heat(h) => draw_heat(area, h, text)?,
            }
        }
        if text && legend_h > 0 {
            draw_legend(&bottom, &self.legend(), self.width())?;
        }
        Ok(())
    }
}

/// Legend entries per row: as many columns as the longest name leaves room for (about 7 px per
/// character at 13 px, plus the swatch).
fn legend_columns((entries, paper): &(Vec<(String, usize)>, bool), width: u32) -> usize {
    let longest = entries
        .iter()
        .map(|(n, _)| n.chars().count())
        .chain(paper.then_some(30))
        .max()
        .unwrap_or(10);
    (width as usize / (longest * 7 + 50)).clamp(1, 6)
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (entries, paper): &(Vec<(String, usize)>, bool),
    width: u32,
) -> Result<(), String> {
    let per_row = legend_columns(&(entries.clone(), *paper), width);
    let col_w = (width as usize / per_row) as i32;
    let style = TextStyle::from(("sans-serif", 13).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    let mut items: Vec<(String, Option<RGBColor>)> = entries
        .iter()
        .map(|(n, c)| (n.clone(), Some(color(*c))))
        .collect();
    if *paper {
        items.push(("paper's value (hollow marker)".into(), None));
    }
    for (i, (name, c)) in items.iter().enumerate() {
        let x = 14 + (i % per_row) as i32 * col_w;
        let y = 8 + (i / per_row) as i32 * LEGEND_ROW as i32 + LEGEND_ROW as i32 / 2;
        match c {
            Some(c) => {
                area.draw(&Rectangle::new([(x, y - 6), (x + 22, y + 6)], c.filled()))
                    .map_err(s)?;
            }
            None => {
                area.draw(&Circle::new(
                    (x + 11, y),
                    6,
                    ShapeStyle::from(BLACK).stroke_width(2),
                ))
                .map_err(s)?;
            }
        }
        area.draw(&Text::new(name.clone(), (x + 30, y), style.clone()))
            .map_err(s)?;
    }
    Ok(())
}

fn builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    text: bool,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(12);
    if text {
        b.caption(title, ("sans-serif", 17))
            .x_label_area_size(50)
            .y_label_area_size(60);
    }
    b
}

/// The x position of series `i` of `k` in category `cat` (categories centred at `cat + 0.5`).
fn offset_x(cat: usize, i: usize, k: usize, width: f64) -> f64 {
    let k = k.max(1) as f64;
    cat as f64 + 0.5 + (i as f64 + 0.5 - k / 2.0) * width / k
}

/// Tick label formatter for category axes with ticks every quarter cell: the name of the category
/// at each cell centre (`i + 0.5`), nothing elsewhere.
fn centre_names(names: Vec<String>) -> impl Fn(&f64) -> String {
    move |v: &f64| {
        let i = v.floor();
        if (v - i - 0.5).abs() < 1e-6 && i >= 0.0 {
            names.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    }
}

fn draw_cats<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    c: &Cats,
    text: bool,
) -> Result<(), String> {
    let n = c.x_names.len().max(1);
    let k = c.series.len().max(1);
    let scale = if c.percent { 100.0 } else { 1.0 };
    let y_max = if c.percent {
        105.0
    } else {
        let top = c
            .series
            .iter()
            .flat_map(|s| s.values.iter().flatten().map(|v| v.hi))
            .chain(
                c.series
                    .iter()
                    .flat_map(|s| s.paper.iter().flatten().copied()),
            )
            .fold(0.0f64, f64::max);
        if top > 0.0 {
            top * 1.1
        } else {
            1.0
        }
    };
    // Below 0 only when a value is (paired differences): the axis then spans the lowest interval.
    let y_min = if c.percent {
        0.0
    } else {
        let bottom = c
            .series
            .iter()
            .flat_map(|s| s.values.iter().flatten().map(|v| v.lo))
            .fold(0.0f64, f64::min);
        1.1 * bottom
    };
    let mut chart = builder(area, &c.title, text)
        .build_cartesian_2d(0.0..n as f64, y_min..y_max)
        .map_err(s)?;
    if text {
        let names = centre_names(c.x_names.clone());
        let percent = c.percent;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(4 * n + 1)
            .x_label_formatter(&names)
            .x_desc(c.x_desc.as_str())
            .y_desc(c.y_desc.as_str())
            .y_label_formatter(&move |v| {
                if percent || y_max - y_min > 5.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                }
            })
            .bold_line_style(RGBColor(225, 225, 225))
            .light_line_style(WHITE)
            .draw()
            .map_err(s)?;
    }
    if y_min < 0.0 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (n as f64, 0.0)],
                ShapeStyle::from(BLACK).stroke_width(1),
            )))
            .map_err(s)?;
    }
    let group_w = match c.style {
        Style::Bars => 0.84,
        Style::Lines => 0.5,
    };
    for (i, series) in c.series.iter().enumerate() {
        let col = color(series.color);
        let pts: Vec<(f64, Summary)> = series
            .values
            .iter()
            .enumerate()
            .filter_map(|(cat, v)| v.map(|v| (offset_x(cat, i, k, group_w), v)))
            .collect();
        match c.style {
            Style::Bars => {
                let half = 0.5 * group_w / k as f64 * 0.9;
                for (x, v) in &pts {
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x - half, 0.0), (x + half, scale * v.mean)],
                            col.filled(),
                        )))
                        .map_err(s)?;
                }
            }
            Style::Lines => {
                let style = ShapeStyle::from(col).stroke_width(2);
                chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|(x, v)| (*x, scale * v.mean)),
                        style,
                    ))
                    .map_err(s)?;
                chart
                    .draw_series(
                        pts.iter()
                            .map(|(x, v)| Circle::new((*x, scale * v.mean), 4, col.filled())),
                    )
                    .map_err(s)?;
            }
        }
        let ink = if c.style == Style::Bars { BLACK } else { col };
        let bar_style = ShapeStyle::from(ink).stroke_width(1);
        for (x, v) in &pts {
            let (lo, hi) = (scale * v.lo, scale * v.hi);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(*x, lo), (*x, hi)],
                    bar_style,
                )))
                .map_err(s)?;
            for y in [lo, hi] {
                let cap =
                    EmptyElement::at((*x, y)) + PathElement::new(vec![(-3, 0), (3, 0)], bar_style);
                chart.draw_series(std::iter::once(cap)).map_err(s)?;
            }
        }
        for (cat, p) in series.paper.iter().enumerate() {
            if let Some(p) = p {
                let x = offset_x(cat, i, k, group_w);
                let ring = EmptyElement::at((x, scale * p))
                    + Circle::new((0, 0), 7, ShapeStyle::from(WHITE).stroke_width(4))
                    + Circle::new((0, 0), 7, ShapeStyle::from(col).stroke_width(2));
                chart.draw_series(std::iter::once(ring)).map_err(s)?;
            }
        }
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
    let (w, _) = area.dim_in_pixel();
    let (map_area, bar_area) = area.split_horizontally(w.saturating_sub(70));
    // Continuous coordinates with cell (col, row) over [col, col + 1] × [row, row + 1]: unlike a
    // segmented axis, they stay well defined for a single row or column.
    let nx = h.x_names.len().max(1);
    let ny = h.y_names.len().max(1);
    let mut chart = builder(&map_area, &h.title, text)
        .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
        .map_err(s)?;
    if text {
        // Ticks every quarter cell; only the cell centres are labelled (as in `draw_cats`).
        let (xf, yf) = (
            centre_names(h.x_names.clone()),
            centre_names(h.y_names.clone()),
        );
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(4 * nx + 1)
            .y_labels(4 * ny + 1)
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .x_desc(h.x_desc.as_str())
            .y_desc(h.y_desc.as_str())
            .draw()
            .map_err(s)?;
    }
    let anchor = Pos::new(HPos::Center, VPos::Center);
    for (row, cells) in h.cells.iter().enumerate() {
        for (col, cell) in cells.iter().enumerate() {
            let (c, r) = (col as f64, row as f64);
            let corners = [(c, r), (c + 1.0, r + 1.0)];
            let fill = match cell {
                Some(v) => heat_color(v.mean).filled(),
                None => RGBColor(225, 225, 225).filled(),
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(corners, fill)))
                .map_err(s)?;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    corners,
                    ShapeStyle::from(WHITE).stroke_width(2),
                )))
                .map_err(s)?;
            if !text {
                continue;
            }
            let at = (c + 0.5, r + 0.5);
            let paper = h.paper.get(row).and_then(|r| r.get(col)).copied().flatten();
            let ink = if cell.is_some_and(|v| v.mean > 0.5) {
                WHITE
            } else {
                BLACK
            };
            let big = TextStyle::from(("sans-serif", 17).into_font())
                .color(&ink)
                .pos(anchor);
            let small = TextStyle::from(("sans-serif", 12).into_font())
                .color(&ink)
                .pos(anchor);
            let mut lines = vec![match cell {
                Some(v) => (format!("{:.0}%", 100.0 * v.mean), -12, big),
                None => ("no runs".to_string(), -12, big),
            }];
            if let Some(v) = cell {
                let interval = format!("[{:.0}, {:.0}] n={}", 100.0 * v.lo, 100.0 * v.hi, v.n);
                lines.push((interval, 6, small.clone()));
            }
            if let Some(p) = paper {
                lines.push((format!("paper {:.1}%", 100.0 * p), 21, small));
            }
            for (t, dy, style) in lines {
                let label = EmptyElement::at(at) + Text::new(t, (0, dy), style);
                chart.draw_series(std::iter::once(label)).map_err(s)?;
            }
        }
    }
    draw_colour_bar(&bar_area, text)
}

/// A vertical colour bar for [`heat_color`], 0–100% success.
fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: bool,
) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = (50i32, h as i32 - 62);
    let span = (bottom - top).max(1);
    for py in top..bottom {
        let t = f64::from(bottom - py) / f64::from(span);
        area.draw(&Rectangle::new(
            [(8, py), (24, py + 1)],
            heat_color(t).filled(),
        ))
        .map_err(s)?;
    }
    area.draw(&Rectangle::new(
        [(8, top), (24, bottom)],
        BLACK.stroke_width(1),
    ))
    .map_err(s)?;
    if text {
        let style = TextStyle::from(("sans-serif", 12).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        for q in [0, 25, 50, 75, 100] {
            let y = bottom - span * q / 100;
            area.draw(&PathElement::new(vec![(24, y), (28, y)], BLACK))
                .map_err(s)?;
            area.draw(&Text::new(format!("{q}%"), (30, y), style.clone()))
                .map_err(s)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Renders `h` without text into an RGB buffer and returns the pixel colour at the centre of
    /// the map area's cell `(col, row)` of an `nx × ny` grid.
    fn cell_pixel(h: &Heat, nx: usize, ny: usize, col: usize, row: usize) -> (u8, u8, u8) {
        let (w, ht) = (400u32, 300u32);
        let mut buf = vec![0u8; (w * ht * 3) as usize];
        {
            let area = BitMapBackend::with_buffer(&mut buf, (w, ht)).into_drawing_area();
            area.fill(&WHITE).unwrap();
            draw_heat(&area, h, false).unwrap();
            area.present().unwrap();
        }
        // Without text the map spans the area minus the 12 px margin and the 70 px colour bar.
        let (x0, x1) = (12.0, f64::from(w - 70) - 12.0);
        let (y0, y1) = (12.0, f64::from(ht) - 12.0);
        let x = x0 + (x1 - x0) * (col as f64 + 0.5) / nx as f64;
        let y = y1 - (y1 - y0) * (row as f64 + 0.5) / ny as f64;
        let i = ((y as u32 * w + x as u32) * 3) as usize;
        (buf[i], buf[i + 1], buf[i + 2])
    }

    fn heat(cells: Vec<Vec<Option<f64>>>) -> Heat {
        let ny = cells.len();
        let nx = cells.first().map_or(0, Vec::len);
        Heat {
            title: String::new(),
            x_desc: String::new(),
            y_desc: String::new(),
            x_names: (0..nx).map(|i| i.to_string()).collect(),
            y_names: (0..ny).map(|i| i.to_string()).collect(),
            cells: cells
                .into_iter()
                .map(|r| {
                    r.into_iter()
                        .map(|v| {
                            v.map(|mean| Summary {
                                n: 1,
                                mean,
                                lo: mean,
                                hi: mean,
                            })
                        })
                        .collect()
                })
                .collect(),
            paper: vec![],
        }
    }

    #[test]
    fn heat_maps_with_one_row_or_one_column_paint_their_cells() {
        let colour = |v: f64| {
            let c = heat_color(v);
            (c.0, c.1, c.2)
        };
        // One column (BC's noise grid: one feedback level), four rows.
        let h = heat(vec![
            vec![Some(0.9)],
            vec![Some(0.1)],
            vec![None],
            vec![Some(1.0)],
        ]);
        assert_eq!(cell_pixel(&h, 1, 4, 0, 0), colour(0.9));
        assert_eq!(cell_pixel(&h, 1, 4, 0, 1), colour(0.1));
        assert_eq!(cell_pixel(&h, 1, 4, 0, 2), (225, 225, 225));
        assert_eq!(cell_pixel(&h, 1, 4, 0, 3), colour(1.0));
        // One row, and a single cell.
        let h = heat(vec![vec![Some(0.8), Some(0.3)]]);
        assert_eq!(cell_pixel(&h, 2, 1, 0, 0), colour(0.8));
        assert_eq!(cell_pixel(&h, 2, 1, 1, 0), colour(0.3));
        let h = heat(vec![vec![Some(0.6)]]);
        assert_eq!(cell_pixel(&h, 1, 1, 0, 0), colour(0.6));
    }
}
