//! Shared look: fonts, colours, marker shapes and the legend panel drawn beside a chart.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The drawing area every figure draws on.
pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

pub(crate) type Drawn<T = ()> = Result<T, Box<dyn std::error::Error>>;

pub(crate) const FONT: &str = "sans-serif";
/// plotters' SVG backend writes `font-size = size / 1.24`; these are the sizes passed to it.
pub(crate) const TITLE_SIZE: f64 = 24.0;
pub(crate) const AXIS_DESC_SIZE: f64 = 19.0;
pub(crate) const TICK_SIZE: f64 = 16.0;
pub(crate) const LEGEND_SIZE: f64 = 16.0;
pub(crate) const NOTE_SIZE: f64 = 14.0;

pub(crate) const INK: RGBColor = RGBColor(40, 40, 40);
pub(crate) const MUTED: RGBColor = RGBColor(110, 110, 110);
pub(crate) const GRID: RGBColor = RGBColor(215, 215, 215);
pub(crate) const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);
pub(crate) const OBSTACLE_FILL: RGBColor = RGBColor(165, 165, 165);
pub(crate) const OBSTACLE_EDGE: RGBColor = RGBColor(95, 95, 95);
pub(crate) const OUTSIDE_MAP: RGBColor = RGBColor(243, 243, 243);
pub(crate) const PLAN: RGBColor = RGBColor(70, 70, 70);
pub(crate) const GOAL_FILL: RGBColor = RGBColor(255, 193, 7);
pub(crate) const DISCOMFORT: RGBColor = RGBColor(214, 39, 40);

/// The tab10 palette (matplotlib's categorical colours).
const TAB10: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// One colour per run: tab10 without its purple, which the pedestrians use, and its grey (the
/// order is the one the figures have always had).
const RUN_COLORS: [RGBColor; 8] = [TAB10[0], TAB10[1], TAB10[2], TAB10[3], TAB10[5], TAB10[9], TAB10[8], TAB10[6]];

/// A categorical colour (cycles).
pub(crate) fn run_color(i: usize) -> RGBColor {
    RUN_COLORS[i % RUN_COLORS.len()]
}

/// Categorical colours for lines of one kind (pedestrians in a distance plot, curves).
pub(crate) fn series_color(i: usize) -> RGBColor {
    TAB10[i % TAB10.len()]
}

type Stops = [(f64, (f64, f64, f64)); 3];

/// The colour at `t` of a three-stop ramp over `[0, 1]` (`t` clamped; not finite: 0).
fn ramp(stops: &Stops, t: f64) -> RGBColor {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let k = if t <= stops[1].0 { 0 } else { 1 };
    let (t0, a) = stops[k];
    let (t1, b) = stops[k + 1];
    let u = (t - t0) / (t1 - t0);
    let mix = |a: f64, b: f64| (a + (b - a) * u).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The pedestrian time ramp: light lavender at `t = 0` to dark purple at `t = 1`.
pub(crate) fn time_color(t: f64) -> RGBColor {
    ramp(&[(0.0, (206.0, 196.0, 232.0)), (0.5, (128.0, 100.0, 184.0)), (1.0, (45.0, 0.0, 90.0))], t)
}

/// The success ramp of the start sweep: red at 0, yellow at ½, green at 1.
pub(crate) fn success_color(rate: f64) -> RGBColor {
    ramp(&[(0.0, (215.0, 48.0, 39.0)), (0.5, (252.0, 211.0, 77.0)), (1.0, (26.0, 152.0, 80.0))], rate)
}

/// The reward ramp of Fig. 2: blue for a punishment (0), near-white at 0 (½), yellow for a
/// reward (1), as the paper's yellow reward zones.
pub(crate) fn reward_color(t: f64) -> RGBColor {
    ramp(&[(0.0, (49.0, 104.0, 174.0)), (0.5, (246.0, 246.0, 240.0)), (1.0, (240.0, 190.0, 20.0))], t)
}

/// Text that reads on `fill`: white on dark colours, ink on light ones.
pub(crate) fn ink_on(fill: &RGBColor) -> RGBColor {
    let luma = 0.299 * fill.0 as f64 + 0.587 * fill.1 as f64 + 0.114 * fill.2 as f64;
    if luma < 140.0 {
        WHITE
    } else {
        INK
    }
}

pub(crate) fn text(size: f64, color: &RGBColor) -> TextStyle<'static> {
    TextStyle { font: (FONT, size).into_font(), color: color.to_backend_color(), pos: Pos::default() }
}

pub(crate) fn text_at(size: f64, color: &RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    text(size, color).pos(Pos::new(h, v))
}

/// A five-pointed star around `(cx, cy)` in pixels.
pub(crate) fn star(cx: i32, cy: i32, r: f64) -> Vec<(i32, i32)> {
    (0..10)
        .map(|k| {
            let a = -std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / 5.0;
            let rr = if k % 2 == 0 { r } else { r * 0.45 };
            (cx + (rr * a.cos()).round() as i32, cy + (rr * a.sin()).round() as i32)
        })
        .collect()
}

/// Draws the goal star (pixel coordinates).
pub(crate) fn draw_star(area: &Area, c: (i32, i32), r: f64) -> Drawn {
    let pts = star(c.0, c.1, r);
    area.draw(&Polygon::new(pts.clone(), GOAL_FILL.filled()))?;
    let mut closed = pts;
    closed.push(closed[0]);
    area.draw(&PathElement::new(closed, INK.stroke_width(1)))?;
    Ok(())
}

/// A local goal's star: small, in `color`, with a dark edge (pixel coordinates).
pub(crate) fn draw_small_star(area: &Area, c: (i32, i32), color: RGBColor) -> Drawn {
    let pts = star(c.0, c.1, 7.0);
    area.draw(&Polygon::new(pts.clone(), color.filled()))?;
    let mut closed = pts;
    closed.push(closed[0]);
    area.draw(&PathElement::new(closed, INK.stroke_width(1)))?;
    Ok(())
}

/// Draws the start marker, a dark square with a white core (pixel coordinates).
pub(crate) fn draw_start(area: &Area, (x, y): (i32, i32)) -> Drawn {
    area.draw(&Rectangle::new([(x - 6, y - 6), (x + 6, y + 6)], INK.filled()))?;
    area.draw(&Rectangle::new([(x - 3, y - 3), (x + 3, y + 3)], WHITE.filled()))?;
    Ok(())
}

/// What a legend row shows before its text.
#[derive(Debug, Clone)]
pub(crate) enum Swatch {
    /// A solid line of the colour and width (px).
    Line(RGBColor, u32),
    /// A thin faded line under a thick one (raw series + moving average).
    RawAndSmooth(RGBColor),
    /// A dashed line.
    Dashed(RGBColor),
    /// A translucent disc with an outline.
    Disc(RGBColor),
    /// A circle outline.
    Ring(RGBColor),
    /// A small cross.
    Cross(RGBColor),
    /// A small filled dot with an outline.
    Dot(RGBColor, RGBColor),
    /// A filled square with an outline.
    Square(RGBColor, RGBColor),
    /// A light band.
    Band(RGBColor),
    /// The pedestrian time ramp.
    Ramp,
    Start,
    Goal,
    /// A small star of the colour (a local goal).
    Star(RGBColor),
    /// A sample time label.
    Label,
    /// No swatch: a heading or a note.
    None,
}

#[derive(Debug, Clone)]
pub(crate) struct LegendEntry {
    pub swatch: Swatch,
    pub text: String,
    /// A smaller, muted note.
    pub note: bool,
}

impl LegendEntry {
    pub fn new(swatch: Swatch, text: impl Into<String>) -> Self {
        Self { swatch, text: text.into(), note: false }
    }

    pub fn note(text: impl Into<String>) -> Self {
        Self { swatch: Swatch::None, text: text.into(), note: true }
    }
}

const SWATCH_W: i32 = 30;
const PAD: i32 = 12;
const ROW: i32 = 22;
const NOTE_ROW: i32 = 18;
const WRAP: usize = 34;

/// Greedy word wrap at `width` characters (a longer word gets its own line).
pub(crate) fn wrap(s: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    for para in s.lines() {
        let mut cur = String::new();
        for word in para.split_whitespace() {
            if !cur.is_empty() && cur.chars().count() + 1 + word.chars().count() > width {
                lines.push(std::mem::take(&mut cur));
            }
            if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(word);
        }
        lines.push(cur);
    }
    if lines.is_empty() {
        lines.push(String::new());
    }
    lines
}

/// A rough text width in px for the SVG font size `size / 1.24` (sans-serif averages ~0.55 em).
pub(crate) fn text_width(s: &str, size: f64) -> i32 {
    (s.chars().count() as f64 * size / 1.24 * 0.56).ceil() as i32
}

fn entry_lines(e: &LegendEntry) -> Vec<String> {
    wrap(&e.text, if e.note { WRAP + 6 } else { WRAP })
}

fn entry_height(e: &LegendEntry) -> i32 {
    let n = entry_lines(e).len() as i32;
    if e.note {
        NOTE_ROW * n
    } else {
        ROW + (n - 1) * (ROW - 4)
    }
}

/// The (width, height) in px the legend needs.
pub(crate) fn legend_size(entries: &[LegendEntry]) -> (u32, u32) {
    let w = entries
        .iter()
        .flat_map(|e| {
            let size = if e.note { NOTE_SIZE } else { LEGEND_SIZE };
            let indent = if matches!(e.swatch, Swatch::None) { 0 } else { SWATCH_W + 8 };
            entry_lines(e).into_iter().map(move |l| indent + text_width(&l, size))
        })
        .max()
        .unwrap_or(0);
    let h: i32 = entries.iter().map(entry_height).sum();
    ((w + 3 * PAD).max(150) as u32, (h + 2 * PAD) as u32)
}

/// Draws the legend box at the top left of `area` (pixel coordinates within `area`).
pub(crate) fn draw_legend(area: &Area, entries: &[LegendEntry], top: i32) -> Drawn {
    if entries.is_empty() {
        return Ok(());
    }
    let (w, h) = legend_size(entries);
    let (x0, y0) = (4, top);
    let (x1, y1) = (x0 + w as i32 - PAD, y0 + h as i32);
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], WHITE.filled()))?;
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], GRID.stroke_width(1)))?;
    let mut y = y0 + PAD + ROW / 2 - 2;
    for e in entries {
        let lines = entry_lines(e);
        let sx = x0 + PAD;
        draw_swatch(area, &e.swatch, (sx, y))?;
        let tx = if matches!(e.swatch, Swatch::None) { sx } else { sx + SWATCH_W + 8 };
        let style = if e.note {
            text_at(NOTE_SIZE, &MUTED, HPos::Left, VPos::Center)
        } else {
            text_at(LEGEND_SIZE, &INK, HPos::Left, VPos::Center)
        };
        let step = if e.note { NOTE_ROW } else { ROW - 4 };
        for (k, l) in lines.iter().enumerate() {
            area.draw(&Text::new(l.clone(), (tx, y + k as i32 * step), style.clone()))?;
        }
        y += entry_height(e);
    }
    Ok(())
}

fn draw_swatch(area: &Area, s: &Swatch, (x, y): (i32, i32)) -> Drawn {
    let (xm, x1) = (x + SWATCH_W / 2, x + SWATCH_W);
    match s {
        Swatch::Line(c, w) => area.draw(&PathElement::new(vec![(x, y), (x1, y)], c.stroke_width(*w)))?,
        Swatch::RawAndSmooth(c) => {
            let zig: Vec<(i32, i32)> =
                (0..=6).map(|k| (x + k * SWATCH_W / 6, y + if k % 2 == 0 { -4 } else { 4 })).collect();
            area.draw(&PathElement::new(zig, c.mix(0.35).stroke_width(1)))?;
            area.draw(&PathElement::new(vec![(x, y), (x1, y)], c.stroke_width(3)))?;
        }
        Swatch::Dashed(c) => area.draw(&DashedPathElement::new(vec![(x, y), (x1, y)], 6, 4, c.stroke_width(2)))?,
        Swatch::Disc(c) => {
            area.draw(&Circle::new((xm, y), 7, c.mix(0.2).filled()))?;
            area.draw(&Circle::new((xm, y), 7, c.stroke_width(2)))?;
        }
        Swatch::Ring(c) => area.draw(&Circle::new((xm, y), 6, c.stroke_width(2)))?,
        Swatch::Cross(c) => area.draw(&Cross::new((xm, y), 4, c.stroke_width(2)))?,
        Swatch::Dot(fill, edge) => {
            area.draw(&Circle::new((xm, y), 4, fill.filled()))?;
            area.draw(&Circle::new((xm, y), 4, edge.stroke_width(1)))?;
        }
        Swatch::Square(fill, edge) => {
            area.draw(&Rectangle::new([(x + 6, y - 7), (x1 - 6, y + 7)], fill.filled()))?;
            area.draw(&Rectangle::new([(x + 6, y - 7), (x1 - 6, y + 7)], edge.stroke_width(1)))?;
        }
        Swatch::Band(c) => area.draw(&Rectangle::new([(x, y - 7), (x1, y + 7)], c.mix(0.15).filled()))?,
        Swatch::Ramp => {
            for k in 0..SWATCH_W {
                let c = time_color(k as f64 / (SWATCH_W - 1) as f64);
                area.draw(&PathElement::new(vec![(x + k, y), (x + k + 1, y)], c.stroke_width(4)))?;
            }
        }
        Swatch::Label => draw_label(area, "4s", (xm, y), NOTE_SIZE, &INK, HPos::Center, VPos::Center)?,
        Swatch::Start => draw_start(area, (xm, y))?,
        Swatch::Goal => draw_star(area, (xm, y), 9.0)?,
        Swatch::Star(c) => draw_small_star(area, (xm, y), *c)?,
        Swatch::None => {}
    }
    Ok(())
}

/// Text on a translucent white box, so that it stays readable over lines.
pub(crate) fn draw_label(
    area: &Area,
    s: &str,
    (x, y): (i32, i32),
    size: f64,
    color: &RGBColor,
    h: HPos,
    v: VPos,
) -> Drawn {
    let w = text_width(s, size) + 4;
    let hgt = (size / 1.24).round() as i32 + 2;
    let x0 = match h {
        HPos::Left => x - 2,
        HPos::Center => x - w / 2,
        HPos::Right => x - w + 2,
    };
    let y0 = match v {
        VPos::Top => y,
        VPos::Center => y - hgt / 2,
        VPos::Bottom => y - hgt,
    };
    area.draw(&Rectangle::new([(x0, y0), (x0 + w, y0 + hgt)], WHITE.mix(0.75).filled()))?;
    area.draw(&Text::new(s.to_string(), (x, y), text_at(size, color, h, v)))?;
    Ok(())
}

/// A horizontal colour bar of the pedestrian time ramp with its end labels.
pub(crate) fn draw_time_bar(area: &Area, (x, y): (i32, i32), width: i32, t_max: f64) -> Drawn {
    for k in 0..width {
        let c = time_color(k as f64 / (width - 1).max(1) as f64);
        area.draw(&Rectangle::new([(x + k, y), (x + k + 1, y + 10)], c.filled()))?;
    }
    area.draw(&Rectangle::new([(x, y), (x + width, y + 10)], MUTED.stroke_width(1)))?;
    let s = text_at(NOTE_SIZE, &MUTED, HPos::Left, VPos::Top);
    area.draw(&Text::new("0 s".to_string(), (x, y + 13), s))?;
    let s = text_at(NOTE_SIZE, &MUTED, HPos::Right, VPos::Top);
    area.draw(&Text::new(format!("{} s", fmt_num(t_max)), (x + width, y + 13), s))?;
    Ok(())
}

/// A short number: integers without decimals, otherwise one decimal.
pub(crate) fn fmt_num(v: f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{:.0}", v)
    } else {
        format!("{:.1}", v)
    }
}

/// The title centred over the whole figure.
pub(crate) fn draw_title(area: &Area, title: &str, width: u32) -> Drawn {
    let s = text_at(TITLE_SIZE, &INK, HPos::Center, VPos::Center);
    area.draw(&Text::new(title.to_string(), (width as i32 / 2, 22), s))?;
    Ok(())
}
