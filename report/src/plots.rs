//! Plots of closed-loop runs, each written as a PNG and an SVG next to each other.
//!
//! - [`time_series`] (and the general [`line_plot`]): several runs overlaid against time, e.g.
//!   body acceleration, suspension travel, tire-load ratio, actuator force, passive against a
//!   controller.
//! - [`spectrum`]: single-sided FFT amplitude of a signal from 0 Hz up to a limit — seed 000
//!   shows the body acceleration over a random road as FFT magnitude 0–20 Hz (body resonance
//!   near 1 Hz, wheel hop near 10 Hz). Computed with [`plant::metrics::amplitude_spectrum`].
//! - [`braking`]: a stop — vehicle speed and each wheel's circumferential speed `ω·R` (top),
//!   longitudinal slip `S = 1 − ω·R / v` as the plant logs it (bottom), against time.
//! - [`stopping_bars`]: stopping distance per surface and configuration, with the
//!   friction-limited floor `v0²/(2·μ·g)` (seed 000 §ABS) drawn over each bar.
//! - [`run_plots`]: the standard set of the above for the runs of one scenario.
//!
//! Every plot has a title, axis labels with units and a legend. Text is rendered with the
//! pure-Rust `ab_glyph` rasteriser, which needs a TrueType font registered at run time: DejaVu
//! Sans from the Debian package `fonts-dejavu-core` ([`DEFAULT_FONT_PATH`]), or the file named
//! by the environment variable [`FONT_ENV`]. Everything here allocates; none of it is on a
//! real-time path.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plant::metrics::{Window, amplitude_spectrum};
use plant::params::VehicleParams;
use plant::scenario::{BrakingSummary, LOG_COLUMNS, RunResult, Scenario, SurfaceName, TickLog};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::Error;

/// Where Debian's `fonts-dejavu-core` installs DejaVu Sans.
pub const DEFAULT_FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Environment variable naming another TrueType font file to use instead.
pub const FONT_ENV: &str = "CHASSIS_PLOT_FONT";

/// Size of every plot, pixels (PNG) or user units (SVG).
pub const PLOT_SIZE: (u32, u32) = (1200, 720);

/// Upper frequency of the standard spectrum plot, Hz (seed 000 shows 0–20 Hz).
pub const SPECTRUM_MAX_HZ: f64 = 20.0;

/// Most points drawn per series; longer series are reduced to the minimum and maximum of
/// equal buckets, which keeps every peak visible.
const MAX_POINTS: usize = 4000;

/// The font family name the plots use (registered under this name).
const FAMILY: &str = "sans-serif";

/// Tableau 10, a palette whose colours stay distinguishable in print and for most colour
/// vision deficiencies.
const PALETTE: [RGBColor; 10] = [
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

const CORNER_NAMES: [&str; 4] = ["front left", "front right", "rear left", "rear right"];
const CORNER_SHORT: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// One line of a plot: `y[i]` against `x[i]`. Non-finite points are skipped.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend entry.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
}

impl Series {
    /// A series from its legend entry and values.
    #[must_use]
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
        }
    }
}

/// Title and axis labels of a plot; axis labels carry their units, e.g. `"time (s)"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Axes<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Label of the horizontal axis, with its unit.
    pub x_label: &'a str,
    /// Label of the vertical axis, with its unit.
    pub y_label: &'a str,
}

/// One bar of [`stopping_bars`].
#[derive(Debug, Clone, PartialEq)]
pub struct StopBar {
    /// Surface (the bar group), e.g. `"dry asphalt"`.
    pub surface: String,
    /// Configuration (the bar colour and legend entry), e.g. `"ABS (PID)"`.
    pub configuration: String,
    /// Stopping distance from brake onset, m.
    pub distance_m: f64,
    /// Friction-limited floor `v0²/(2·μ·g)`, m.
    pub floor_m: f64,
}

impl StopBar {
    /// A bar from a run's braking figures.
    #[must_use]
    pub fn from_summary(
        surface: impl Into<String>,
        configuration: impl Into<String>,
        braking: &BrakingSummary,
    ) -> Self {
        Self {
            surface: surface.into(),
            configuration: configuration.into(),
            distance_m: braking.stopping_distance_m,
            floor_m: braking.distance_floor_m,
        }
    }
}

/// One wheel of a [`BrakingTrace`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WheelTrace {
    /// Legend entry, e.g. `"FL"`.
    pub label: String,
    /// Circumferential speed `ω·R`, m/s.
    pub speed_mps: Vec<f64>,
    /// Longitudinal slip, dimensionless.
    pub slip: Vec<f64>,
}

/// The signals of a stop, sample-aligned.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BrakingTrace {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Vehicle speed, m/s.
    pub vehicle_speed_mps: Vec<f64>,
    /// Each wheel the model has.
    pub wheels: Vec<WheelTrace>,
}

impl BrakingTrace {
    /// The trace of a run's tick log, with the vehicle's wheel radius (m) turning wheel spin
    /// (rad/s) into circumferential speed.
    #[must_use]
    pub fn from_log(log: &TickLog, wheel_radius_m: f64) -> Self {
        let wheels = (0..4)
            .filter(|&c| log.corner_used[c])
            .map(|c| WheelTrace {
                label: CORNER_SHORT[c].to_string(),
                speed_mps: log
                    .corner_column("wheel_speed_radps", c)
                    .iter()
                    .map(|w| w * wheel_radius_m)
                    .collect(),
                slip: log.corner_column("slip", c),
            })
            .collect();
        Self {
            t_s: log.column(col("t_s")),
            vehicle_speed_mps: log.column(col("vehicle_speed_mps")),
            wheels,
        }
    }
}

fn col(name: &str) -> usize {
    LOG_COLUMNS
        .iter()
        .position(|c| *c == name)
        .expect("a column of the tick log")
}

/// Registers the label font with plotters once per process; later calls return the first
/// outcome.
///
/// # Errors
/// [`Error::Font`] when the file is missing or is not a font.
pub fn ensure_font() -> Result<(), Error> {
    static REGISTERED: OnceLock<Result<(), (PathBuf, String)>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let path = std::env::var_os(FONT_ENV)
                .filter(|p| !p.is_empty())
                .map_or_else(|| PathBuf::from(DEFAULT_FONT_PATH), PathBuf::from);
            let bytes = std::fs::read(&path).map_err(|e| (path.clone(), e.to_string()))?;
            // plotters keeps registered fonts for the life of the process and wants a
            // 'static slice: the file is read once and kept.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font(FAMILY, FontStyle::Normal, bytes)
                .map_err(|_| (path.clone(), "not a TrueType/OpenType font".to_string()))
        })
        .clone()
        .map_err(|(path, reason)| Error::Font { path, reason })
}

/// `stem` with `.ext` appended (not replacing anything after a dot in the stem).
fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = OsString::from(stem.as_os_str());
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can be drawn on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Draws `fig` into `<stem>.png` and `<stem>.svg`; returns both paths.
fn render(stem: &Path, fig: &impl Figure) -> Result<Vec<PathBuf>, Error> {
    ensure_font()?;
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let png = with_ext(stem, "png");
    let svg = with_ext(stem, "svg");
    let fail = |path: &Path, message: String| Error::Draw {
        path: path.to_path_buf(),
        message,
    };
    {
        let root = BitMapBackend::new(&png, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|()| fig.draw(&root))
            .and_then(|()| root.present())
            .map_err(|e| fail(&png, e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|()| fig.draw(&root))
            .and_then(|()| root.present())
            .map_err(|e| fail(&svg, e.to_string()))?;
    }
    Ok(vec![png, svg])
}

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Finite points of a series, reduced to at most [`MAX_POINTS`] by keeping the minimum and
/// maximum of each bucket in time order.
fn points(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let all: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(&a, &b)| (a, b))
        .collect();
    if all.len() <= MAX_POINTS {
        return all;
    }
    let bucket = all.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS);
    for chunk in all.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        out.push(chunk[lo.min(hi)]);
        if lo != hi {
            out.push(chunk[lo.max(hi)]);
        }
    }
    out
}

/// `[lo, hi]` of the values with 5 % padding, and a unit-wide range around a constant.
fn padded(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold(None, |acc: Option<(f64, f64)>, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })?;
    let span = hi - lo;
    if span > 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        Some((lo - 0.05 * span, hi + 0.05 * span))
    } else {
        let half = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        Some((lo - half, hi + half))
    }
}

/// Exact `[lo, hi]` of the values (no padding), for the time axis.
fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold(None, |acc: Option<(f64, f64)>, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })?;
    Some(if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, hi + 0.5)
    })
}

/// Tick-label format for an axis spanning `range`: as many decimals as the finest label step
/// plotters can choose (at least a tenth of the span, at most 10 labels) needs, and no "-0".
fn ticks(range: (f64, f64)) -> impl Fn(&f64) -> String {
    let step = (range.1 - range.0).abs() / 10.0;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 12.0) as usize
    } else {
        0
    };
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    }
}

fn check_series(series: &[Series]) -> Result<(), Error> {
    for s in series {
        if s.x.len() != s.y.len() {
            return Err(Error::LengthMismatch {
                label: s.label.clone(),
                x_len: s.x.len(),
                y_len: s.y.len(),
            });
        }
    }
    Ok(())
}

/// A line in a panel: points, legend entry, colour, width.
struct Line {
    label: String,
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    width: u32,
}

/// One set of axes with lines.
struct Panel<'a> {
    caption: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x: (f64, f64),
    y: (f64, f64),
    lines: Vec<Line>,
}

impl Panel<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        caption_size: u32,
    ) -> DrawResult<DB> {
        let mut chart = ChartBuilder::on(area)
            .caption(self.caption, (FAMILY, caption_size))
            .margin(12)
            .x_label_area_size(52)
            .y_label_area_size(88)
            .build_cartesian_2d(self.x.0..self.x.1, self.y.0..self.y.1)?;
        let fx = ticks(self.x);
        let fy = ticks(self.y);
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for line in &self.lines {
            let style = line.colour.stroke_width(line.width);
            chart
                .draw_series(LineSeries::new(line.points.iter().copied(), style))?
                .label(line.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

fn lines_of(series: &[Series]) -> Vec<Line> {
    series
        .iter()
        .enumerate()
        .map(|(i, s)| Line {
            label: s.label.clone(),
            points: points(&s.x, &s.y),
            colour: colour(i),
            width: 2,
        })
        .collect()
}

struct Single<'a>(Panel<'a>);

impl Figure for Single<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        self.0.draw(root, 26)
    }
}

/// Overlaid lines with the given title and axis labels, written to `<out_stem>.png` and
/// `<out_stem>.svg` (the directory is created). The axes span the finite data.
///
/// # Errors
/// [`Error::LengthMismatch`], [`Error::NoData`] when no series has a finite point,
/// [`Error::Font`], [`Error::Io`], [`Error::Draw`].
pub fn line_plot(
    out_stem: &Path,
    axes: &Axes<'_>,
    series: &[Series],
) -> Result<Vec<PathBuf>, Error> {
    check_series(series)?;
    let lines = lines_of(series);
    let no_data = || Error::NoData {
        what: axes.title.to_string(),
    };
    let x = extent(lines.iter().flat_map(|l| l.points.iter().map(|p| p.0))).ok_or_else(no_data)?;
    let y = padded(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1))).ok_or_else(no_data)?;
    render(
        out_stem,
        &Single(Panel {
            caption: axes.title,
            x_label: axes.x_label,
            y_label: axes.y_label,
            x,
            y,
            lines,
        }),
    )
}

/// Overlaid time series (`x` in seconds): [`line_plot`] with the horizontal axis
/// "time (s)". `y_label` carries the unit, e.g. `"body acceleration (m/s²)"`.
///
/// # Errors
/// As [`line_plot`].
pub fn time_series(
    out_stem: &Path,
    title: &str,
    y_label: &str,
    series: &[Series],
) -> Result<Vec<PathBuf>, Error> {
    line_plot(
        out_stem,
        &Axes {
            title,
            x_label: "time (s)",
            y_label,
        },
        series,
    )
}

/// Single-sided FFT amplitude (Hann window, coherent gain divided out, see
/// [`amplitude_spectrum`]) of each signal from 0 to `max_freq_hz`, overlaid. `signals` are
/// `(legend entry, samples)` at `sample_rate_hz`; `y_label` names the amplitude and its
/// unit, e.g. `"|body acceleration| (m/s²)"`.
///
/// # Errors
/// [`Error::Spectrum`] for a signal the FFT rejects (fewer than 2 samples, non-finite
/// values, bad rate); otherwise as [`line_plot`].
pub fn spectrum(
    out_stem: &Path,
    title: &str,
    y_label: &str,
    signals: &[(&str, &[f64])],
    sample_rate_hz: f64,
    max_freq_hz: f64,
) -> Result<Vec<PathBuf>, Error> {
    let mut series = Vec::with_capacity(signals.len());
    for (label, x) in signals {
        let s =
            amplitude_spectrum(x, sample_rate_hz, max_freq_hz, Window::Hann).map_err(|source| {
                Error::Spectrum {
                    label: (*label).to_string(),
                    source,
                }
            })?;
        series.push(Series::new(*label, s.freq_hz, s.values));
    }
    check_series(&series)?;
    let lines = lines_of(&series);
    let y = padded(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)))
        .map(|(_, hi)| (0.0, hi))
        .ok_or_else(|| Error::NoData {
            what: title.to_string(),
        })?;
    render(
        out_stem,
        &Single(Panel {
            caption: title,
            x_label: "frequency (Hz)",
            y_label,
            x: (0.0, max_freq_hz.max(f64::MIN_POSITIVE)),
            y,
            lines,
        }),
    )
}

struct BrakingFigure<'a> {
    title: &'a str,
    speeds: Panel<'a>,
    slips: Panel<'a>,
}

impl Figure for BrakingFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let body = root.titled(self.title, (FAMILY, 26))?;
        let panels = body.split_evenly((2, 1));
        self.speeds.draw(&panels[0], 18)?;
        self.slips.draw(&panels[1], 18)
    }
}

/// A stop: vehicle speed and wheel circumferential speeds (m/s) in the top panel, wheel slip
/// in the bottom one, both against time; slip is drawn within −0.1…1.05 (0 rolling freely,
/// 1 locked).
///
/// # Errors
/// [`Error::LengthMismatch`] when a signal is not aligned with `t_s`,
/// [`Error::NoData`] for an empty trace; otherwise as [`line_plot`].
pub fn braking(out_stem: &Path, title: &str, trace: &BrakingTrace) -> Result<Vec<PathBuf>, Error> {
    let t = &trace.t_s;
    let mut speed = vec![Series::new(
        "vehicle",
        t.clone(),
        trace.vehicle_speed_mps.clone(),
    )];
    let mut slip = Vec::new();
    for w in &trace.wheels {
        speed.push(Series::new(
            format!("wheel {} (ω·R)", w.label),
            t.clone(),
            w.speed_mps.clone(),
        ));
        slip.push(Series::new(
            format!("wheel {}", w.label),
            t.clone(),
            w.slip.clone(),
        ));
    }
    check_series(&speed)?;
    check_series(&slip)?;
    let no_data = || Error::NoData {
        what: title.to_string(),
    };
    let (t0, t1) = extent(t.iter().copied()).ok_or_else(no_data)?;
    // Show the stop and a little of the standstill after it, not the whole record.
    let moving = trace
        .vehicle_speed_mps
        .iter()
        .rposition(|v| v.abs() > STANDSTILL_MPS)
        .and_then(|i| t.get(i).copied());
    let x = match moving {
        Some(t_stop) if t_stop > t0 => (t0, t1.min(t_stop + (0.15 * (t_stop - t0)).max(0.5))),
        _ => (t0, t1),
    };
    let crop = |lines: &mut Vec<Line>| {
        for l in lines {
            l.points.retain(|p| p.0 <= x.1);
        }
    };
    let mut speed_lines = lines_of(&speed);
    speed_lines[0].colour = BLACK;
    speed_lines[0].width = 3;
    let wheels = trace.wheels.len();
    for (l, i) in speed_lines.iter_mut().skip(1).zip(0..) {
        l.colour = colour(i);
        // Wheels often coincide in pairs: earlier ones wider, so later ones leave them visible.
        l.width = wheel_width(i, wheels);
    }
    let mut slip_lines = lines_of(&slip);
    for (i, l) in slip_lines.iter_mut().enumerate() {
        l.width = wheel_width(i, wheels);
    }
    crop(&mut speed_lines);
    crop(&mut slip_lines);
    let v = padded(
        speed_lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1)),
    )
    .ok_or_else(no_data)?;
    let s = padded(slip_lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)))
        .map_or((-0.05, 1.05), |(lo, hi)| (lo.max(-0.1), hi.min(1.05)));
    render(
        out_stem,
        &BrakingFigure {
            title,
            speeds: Panel {
                caption: "vehicle and wheel speed",
                x_label: "time (s)",
                y_label: "speed (m/s)",
                x,
                y: (v.0.min(0.0), v.1),
                lines: speed_lines,
            },
            slips: Panel {
                caption: "longitudinal slip S = 1 − ω·R/v",
                x_label: "time (s)",
                y_label: "slip (–)",
                x,
                y: s,
                lines: slip_lines,
            },
        },
    )
}

/// Below this vehicle speed the car is at a standstill, m/s (for cropping braking plots).
const STANDSTILL_MPS: f64 = 0.05;

#[allow(clippy::cast_possible_truncation)]
fn wheel_width(i: usize, n: usize) -> u32 {
    (1 + n.saturating_sub(i)).min(5) as u32
}

struct BarsFigure<'a> {
    title: &'a str,
    surfaces: Vec<String>,
    configurations: Vec<String>,
    /// (surface index, configuration index) → (distance, floor).
    values: BTreeMap<(usize, usize), (f64, f64)>,
    y_max: f64,
}

/// A horizontal axis of named categories at 0, 1, 2, … (bars are drawn around them).
struct Categories<'a> {
    names: &'a [String],
    linear: RangedCoordf64,
}

impl Ranged for Categories<'_> {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, _hint: Hint) -> Vec<f64> {
        #[allow(clippy::cast_precision_loss)]
        (0..self.names.len()).map(|i| i as f64).collect()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.linear.range()
    }
}

impl ValueFormatter<f64> for Categories<'_> {
    fn format_ext(&self, value: &f64) -> String {
        let i = value.round();
        if (value - i).abs() < 1e-9 && i >= 0.0 {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            self.names.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    }
}

impl Figure for BarsFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let n = self.surfaces.len();
        let k = self.configurations.len();
        #[allow(clippy::cast_precision_loss)]
        let (nf, kf) = (n as f64, k as f64);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, (FAMILY, 26))
            .margin(12)
            .x_label_area_size(52)
            .y_label_area_size(88)
            .build_cartesian_2d(
                Categories {
                    names: &self.surfaces,
                    linear: (-0.5..nf - 0.5).into(),
                },
                0.0..self.y_max,
            )?;
        let fy = ticks((0.0, self.y_max));
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("surface")
            .y_desc("stopping distance (m)")
            .y_label_formatter(&fy)
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let group = 0.8;
        let width = group / kf;
        let bar = |s: usize, c: usize| {
            #[allow(clippy::cast_precision_loss)]
            let x0 = s as f64 - group / 2.0 + c as f64 * width;
            (x0 + 0.06 * width, x0 + 0.94 * width)
        };
        let value_style = TextStyle::from((FAMILY, 14).into_font())
            .pos(Pos::new(HPos::Center, VPos::Bottom))
            .color(&BLACK);
        for (c, name) in self.configurations.iter().enumerate() {
            let fill = colour(c).filled();
            let rects: Vec<_> = self
                .values
                .iter()
                .filter(|((_, cc), _)| *cc == c)
                .map(|(&(s, _), &(d, _))| {
                    let (x0, x1) = bar(s, c);
                    Rectangle::new([(x0, 0.0), (x1, d)], fill)
                })
                .collect();
            chart
                .draw_series(rects)?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], fill));
        }
        let floor_style = BLACK.stroke_width(3);
        let floors: Vec<_> = self
            .values
            .iter()
            .map(|(&(s, c), &(_, f))| {
                let (x0, x1) = bar(s, c);
                PathElement::new(vec![(x0 - 0.01, f), (x1 + 0.01, f)], floor_style)
            })
            .collect();
        chart
            .draw_series(floors)?
            .label("floor v0²/(2·μ·g)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], floor_style));
        let labels: Vec<_> = self
            .values
            .iter()
            .map(|(&(s, c), &(d, f))| {
                let (x0, x1) = bar(s, c);
                let top = d.max(f) + 0.01 * self.y_max;
                Text::new(
                    format!("{d:.1}"),
                    ((x0 + x1) / 2.0, top),
                    value_style.clone(),
                )
            })
            .collect();
        chart.draw_series(labels)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

/// Stopping distance bars, grouped by surface (in order of first appearance) and coloured by
/// configuration, each with its `v0²/(2·μ·g)` floor as a black line across the bar and its
/// distance (m) written above it.
///
/// # Errors
/// [`Error::NoData`] without a finite positive bar; otherwise as [`line_plot`].
pub fn stopping_bars(
    out_stem: &Path,
    title: &str,
    bars: &[StopBar],
) -> Result<Vec<PathBuf>, Error> {
    let mut surfaces: Vec<String> = Vec::new();
    let mut configurations: Vec<String> = Vec::new();
    let mut values = BTreeMap::new();
    let index = |list: &mut Vec<String>, name: &str| {
        list.iter().position(|s| s == name).unwrap_or_else(|| {
            list.push(name.to_string());
            list.len() - 1
        })
    };
    for b in bars {
        if !(b.distance_m.is_finite() && b.floor_m.is_finite()) {
            continue;
        }
        let s = index(&mut surfaces, &b.surface);
        let c = index(&mut configurations, &b.configuration);
        values.insert((s, c), (b.distance_m, b.floor_m));
    }
    let top = values.values().fold(0.0_f64, |m, &(d, f)| m.max(d).max(f));
    if values.is_empty() || top <= 0.0 {
        return Err(Error::NoData {
            what: title.to_string(),
        });
    }
    // Headroom for the value labels and the legend.
    let y_max = top * (1.25 + 0.06 * configurations.len() as f64);
    render(
        out_stem,
        &BarsFigure {
            title,
            surfaces,
            configurations,
            values,
            y_max,
        },
    )
}

/// Human name of a surface, as in the seed tables.
#[must_use]
pub fn surface_label(s: SurfaceName) -> &'static str {
    match s {
        SurfaceName::DryAsphalt => "dry asphalt",
        SurfaceName::WetAsphalt => "wet asphalt",
        SurfaceName::WetEarth => "wet earth",
        SurfaceName::Snow => "snow",
    }
}

/// Wheel radius of a vehicle with wheel-spin dynamics, m.
fn wheel_radius_m(s: &Scenario) -> Option<f64> {
    match &s.vehicle {
        VehicleParams::FullAirBraking(p) => Some(p.wheel.radius_m),
        _ => None,
    }
}

/// A file-name-safe form of a label: lower-case ASCII letters, digits and single `_`s.
pub(crate) fn slug(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        if ch.is_ascii_alphanumeric() {
            out.push(ch.to_ascii_lowercase());
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// The standard plots of one scenario's runs, each labelled in the legend by its name
/// (e.g. `[("passive", &a), ("skyhook", &b)]`), written into `out_dir`:
///
/// - `body_accel`, `suspension_travel`, `tire_load_ratio`, `actuator_force`: time series of
///   every run overlaid (the first corner the model has — front left — for per-corner
///   signals); the actuator plot is left out when no run applies any force;
/// - `body_accel_fft`: FFT amplitude of the body acceleration, 0–20 Hz;
/// - when the scenario brakes: `braking_<run>` per run and `stopping_distance` (one bar per
///   run, with the floor).
///
/// Returns every file written (PNG and SVG of each plot).
///
/// # Errors
/// As the plot functions; [`Error::NoData`] when `runs` is empty.
pub fn run_plots(
    out_dir: &Path,
    scenario: &Scenario,
    runs: &[(&str, &RunResult)],
) -> Result<Vec<PathBuf>, Error> {
    let name = &scenario.file.name;
    let Some(first) = runs.first() else {
        return Err(Error::NoData {
            what: format!("plots of {name}"),
        });
    };
    let corner = (0..4).find(|&c| first.1.log.corner_used[c]).unwrap_or(0);
    let several_corners = first.1.log.corner_used.iter().filter(|&&u| u).count() > 1;
    let at = if several_corners {
        format!(", {}", CORNER_NAMES[corner])
    } else {
        String::new()
    };
    let t_col = col("t_s");
    let series = |f: &dyn Fn(&RunResult) -> Vec<f64>| -> Vec<Series> {
        runs.iter()
            .map(|(label, r)| Series::new(*label, r.log.column(t_col), f(r)))
            .collect()
    };
    let mut files = Vec::new();
    files.extend(time_series(
        &out_dir.join("body_accel"),
        &format!("Body acceleration — {name}"),
        "body heave acceleration (m/s²)",
        &series(&|r| r.log.column(col("heave_accel_mps2"))),
    )?);
    files.extend(time_series(
        &out_dir.join("suspension_travel"),
        &format!("Suspension travel{at} — {name}"),
        "suspension travel zs − zu (mm)",
        &series(&|r| {
            r.log
                .corner_column("deflection_m", corner)
                .iter()
                .map(|x| x * 1000.0)
                .collect()
        }),
    )?);
    files.extend(time_series(
        &out_dir.join("tire_load_ratio"),
        &format!("Dynamic tire load / static load{at} — {name}"),
        "tire-load ratio (F − F_static)/F_static (–)",
        &series(&|r| {
            let stat = r.log.static_tire_force_n[corner];
            r.log
                .corner_column("tire_force_n", corner)
                .iter()
                .map(|f| (f - stat) / stat)
                .collect()
        }),
    )?);
    let force = series(&|r| r.log.corner_column("actuator_force_n", corner));
    if force.iter().any(|s| s.y.iter().any(|f| *f != 0.0)) {
        files.extend(time_series(
            &out_dir.join("actuator_force"),
            &format!("Actuator force{at} — {name}"),
            "actuator force (N)",
            &force,
        )?);
    }
    let accel: Vec<(String, Vec<f64>)> = runs
        .iter()
        .map(|(label, r)| ((*label).to_string(), r.log.column(col("heave_accel_mps2"))))
        .collect();
    let signals: Vec<(&str, &[f64])> = accel
        .iter()
        .map(|(l, x)| (l.as_str(), x.as_slice()))
        .collect();
    files.extend(spectrum(
        &out_dir.join("body_accel_fft"),
        &format!("Body acceleration spectrum — {name}"),
        "FFT amplitude of body acceleration (m/s²)",
        &signals,
        scenario.file.loop_rate_hz,
        SPECTRUM_MAX_HZ,
    )?);
    if scenario.file.braking.is_some()
        && let Some(radius) = wheel_radius_m(scenario)
    {
        let surface = surface_label(scenario.file.surface);
        let mut bars = Vec::new();
        for (label, r) in runs {
            files.extend(braking(
                &out_dir.join(format!("braking_{}", slug(label))),
                &format!("Braking, {label} — {name}"),
                &BrakingTrace::from_log(&r.log, radius),
            )?);
            if let Some(b) = &r.metrics.braking {
                bars.push(StopBar::from_summary(surface, *label, b));
            }
        }
        if !bars.is_empty() {
            files.extend(stopping_bars(
                &out_dir.join("stopping_distance"),
                &format!("Stopping distance — {name}"),
                &bars,
            )?);
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_extremes_and_order() {
        let n = 3 * MAX_POINTS + 7;
        #[allow(clippy::cast_precision_loss)]
        let x: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let mut y: Vec<f64> = x.iter().map(|t| (t * 0.01).sin()).collect();
        y[1234] = 50.0;
        y[5000] = -40.0;
        let p = points(&x, &y);
        assert!(p.len() <= MAX_POINTS);
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(p.contains(&(1234.0, 50.0)));
        assert!(p.contains(&(5000.0, -40.0)));
    }

    #[test]
    fn ranges_pad_and_handle_constants() {
        assert_eq!(padded([0.0, 0.0].into_iter()), Some((-1.0, 1.0)));
        let (lo, hi) = padded([1.0, 3.0, f64::NAN].into_iter()).unwrap();
        assert!((lo - 0.9).abs() < 1e-12 && (hi - 3.1).abs() < 1e-12);
        assert_eq!(padded(std::iter::empty()), None);
        assert_eq!(extent([2.0, 5.0].into_iter()), Some((2.0, 5.0)));
    }

    #[test]
    fn tick_labels_have_the_decimals_the_step_needs() {
        let f = ticks((-6.6, 6.6));
        assert_eq!((f(&-6.0), f(&2.0)), ("-6".to_string(), "2".to_string()));
        let f = ticks((-0.66, 0.66));
        assert_eq!(
            (f(&-0.2), f(&-0.0), f(&-1e-17)),
            ("-0.2".into(), "0.0".into(), "0.0".into())
        );
        let f = ticks((0.0, 0.4));
        assert_eq!(f(&0.05), "0.05");
    }

    #[test]
    fn stems_keep_dots_and_slugs_are_safe() {
        assert_eq!(
            with_ext(Path::new("out/v12.5"), "png"),
            PathBuf::from("out/v12.5.png")
        );
        assert_eq!(slug("ABS (PID slip control)"), "abs_pid_slip_control");
    }
}
