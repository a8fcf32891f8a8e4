//! `chassis-report`: the seed tables and plots, and summaries of recorded runs.
//!
//! ```text
//! chassis-report seeds --out docs          # every seed table in-process → docs/RESULTS.md,
//!                                          # docs/summary.json, docs/plots/*.png
//! chassis-report run out/vecu              # a vecu recording (truth.csv, metrics.json)
//!                                          # → out/vecu/REPORT.md, out/vecu/plots/*.png
//! ```
//!
//! Plots need a TrueType font (DejaVu Sans from `fonts-dejavu-core`, or the file named by
//! `CHASSIS_PLOT_FONT`). Exit status 0 on success, 1 on any error.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use plant::scenario::{
    LOG_COLUMNS, LOG_CORNER_COLUMNS, RunResult, Scenario, SurfaceName, TickLog, run,
};
use rayon::prelude::*;
use report::braking::{self, KeptRun, short_label};
use report::markdown::{self, PlotRef};
use report::plots::{self, BrakingTrace, Series, StopBar};

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Seed tables, plots and run summaries for chassis-hil"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run every seed table in-process; write OUT/RESULTS.md, OUT/summary.json and
    /// OUT/plots/*.png.
    Seeds {
        /// Output directory (the repository's is `docs`).
        #[arg(long)]
        out: PathBuf,
        /// Repository root (where `configs/` is).
        #[arg(long, default_value = ".")]
        root: PathBuf,
        /// Keep the SVG twin of every PNG.
        #[arg(long)]
        svg: bool,
        /// Tables only, no plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// Summarise a recording directory written by `vecu --out DIR` (truth.csv, and
    /// metrics.json when the run completed): DIR/REPORT.md and DIR/plots/*.png.
    Run {
        /// The recording directory.
        dir: PathBuf,
        /// Keep the SVG twin of every PNG.
        #[arg(long)]
        svg: bool,
    },
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("chassis-report: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Seeds {
            out,
            root,
            svg,
            no_plots,
        } => seeds(&out, &root, svg, no_plots),
        Command::Run { dir, svg } => run_dir(&dir, svg),
    }
}

/// Keeps the PNGs of a plot's files (and the SVGs when asked), returning the PNG name.
fn keep(files: Vec<PathBuf>, svg: bool) -> anyhow::Result<Option<String>> {
    let mut png = None;
    for f in files {
        match f.extension().and_then(|e| e.to_str()) {
            Some("png") => png = f.file_name().map(|n| n.to_string_lossy().into_owned()),
            Some("svg") if !svg => {
                std::fs::remove_file(&f).with_context(|| format!("removing {}", f.display()))?;
            }
            _ => {}
        }
    }
    Ok(png)
}

/// Collects the plots that could be drawn; a plot that fails is reported and left out.
struct PlotList {
    dir: PathBuf,
    svg: bool,
    refs: Vec<PlotRef>,
}

impl PlotList {
    fn add(
        &mut self,
        caption: &str,
        drawn: Result<Vec<PathBuf>, report::Error>,
    ) -> anyhow::Result<()> {
        match drawn {
            Ok(files) => {
                if let Some(file) = keep(files, self.svg)? {
                    self.refs.push(PlotRef {
                        file,
                        caption: caption.to_string(),
                    });
                }
            }
            Err(e @ report::Error::Font { .. }) => return Err(e.into()),
            Err(e) => eprintln!("chassis-report: plot {caption:?} left out: {e}"),
        }
        Ok(())
    }
    fn stem(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

fn seeds(out: &Path, root: &Path, svg: bool, no_plots: bool) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let (results, runs) = markdown::compute(root).context("seed 000 braking tables")?;
    eprintln!(
        "chassis-report: tables in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    if let Err(e) = &results.suspension {
        eprintln!("chassis-report: suspension tables not available: {e}");
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut list = PlotList {
        dir: out.join("plots"),
        svg,
        refs: Vec::new(),
    };
    if !no_plots {
        plots::ensure_font()?;
        seed000_plots(&mut list, &runs.braking, root)?;
        let rate = runs
            .random_road
            .first()
            .map_or(500.0, |(_, r)| r.metrics.loop_rate_hz);
        random_road_plots(&mut list, &runs.random_road, rate)?;
        seed002_plots(&mut list, root)?;
    }
    let doc = markdown::document(&results, "plots", &list.refs);
    std::fs::write(out.join("RESULTS.md"), doc)
        .with_context(|| format!("writing {}/RESULTS.md", out.display()))?;
    let json = serde_json::to_string_pretty(&results)?;
    std::fs::write(out.join("summary.json"), json + "\n")
        .with_context(|| format!("writing {}/summary.json", out.display()))?;
    eprintln!(
        "chassis-report: wrote {0}/RESULTS.md, {0}/summary.json and {1} plots in {2:.1} s",
        out.display(),
        list.refs.len(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn wheel_radius(sc: &Scenario) -> f64 {
    match &sc.vehicle {
        plant::params::VehicleParams::FullAirBraking(p) => p.wheel.radius_m,
        _ => 0.0,
    }
}

fn find<'a>(runs: &'a [KeptRun], key: &str, s: SurfaceName) -> Option<&'a KeptRun> {
    runs.iter()
        .find(|r| r.configuration.key == key && r.surface == s)
}

fn seed000_plots(list: &mut PlotList, runs: &[KeptRun], root: &Path) -> anyhow::Result<()> {
    // Stopping distance per surface and configuration, with the floor.
    let bars: Vec<StopBar> =
        runs.iter()
            .filter_map(|r| {
                r.result.metrics.braking.as_ref().map(|b| {
                    StopBar::from_summary(short_label(r.surface), r.configuration.label, b)
                })
            })
            .collect();
    let caption = "Seed 000: stopping distance from 21.6 m/s per surface and configuration (black line: v0²/(2·μp·g))";
    list.add(
        caption,
        plots::stopping_bars(
            &list.stem("seed000_stopping_distance"),
            "Stopping distance, with the floor v0²/(2·μp·g)",
            &bars,
        ),
    )?;
    let files = braking::Files::new(root);
    let sc = Scenario::load(files.scenario(SurfaceName::DryAsphalt))?;
    let radius = wheel_radius(&sc);
    for (key, surface, name, title) in [
        (
            braking::TABLE4.key,
            SurfaceName::DryAsphalt,
            "seed000_braking_dry_no_abs",
            "Seed 000, dry asphalt, passive suspension without ABS (wheels lock)",
        ),
        (
            "passive_abs",
            SurfaceName::DryAsphalt,
            "seed000_braking_dry_abs",
            "Seed 000, dry asphalt, passive suspension with ABS",
        ),
        (
            "passive_abs",
            SurfaceName::Snow,
            "seed000_braking_snow_abs",
            "Seed 000, snow, passive suspension with ABS",
        ),
        (
            "tuned_integrated_abs",
            SurfaceName::DryAsphalt,
            "seed000_braking_dry_tuned_integrated_abs",
            "Seed 000, dry asphalt, controlled by tuning with integrated ABS",
        ),
    ] {
        if let Some(r) = find(runs, key, surface) {
            let trace = BrakingTrace::from_log(&r.result.log, radius);
            list.add(title, plots::braking(&list.stem(name), title, &trace))?;
        }
    }
    // Brake pressure at the front-left wheel on dry asphalt, every ABS configuration, up to
    // half a second after the last stop.
    let dry: Vec<&KeptRun> = braking::TABLE5
        .iter()
        .filter_map(|c| find(runs, c.key, SurfaceName::DryAsphalt))
        .collect();
    let until = dry
        .iter()
        .filter_map(|r| r.result.metrics.braking.as_ref())
        .map(|b| b.stopping_time_s)
        .fold(0.0, f64::max)
        + 0.5;
    let series: Vec<Series> = dry
        .iter()
        .map(|r| {
            let log = &r.result.log;
            let t = log.column(0);
            let n = t.iter().take_while(|x| **x <= until).count();
            Series::new(
                r.configuration.label,
                t[..n].to_vec(),
                log.corner_column("brake_pressure_kpa", 0)[..n]
                    .iter()
                    .map(|p| p / 1000.0)
                    .collect(),
            )
        })
        .collect();
    let title = "Seed 000, dry asphalt: front-left brake pressure under ABS";
    list.add(
        title,
        plots::time_series(
            &list.stem("seed000_brake_pressure_dry"),
            title,
            "wheel-cylinder pressure (MPa)",
            &series,
        ),
    )?;
    Ok(())
}

/// Seed 000 §B: the air-suspension car on the seed's random road (eq 64), passive against the
/// NN-predictive control, as time series and FFT magnitude 0–20 Hz.
fn random_road_plots(
    list: &mut PlotList,
    runs: &[(String, RunResult)],
    rate: f64,
) -> anyhow::Result<()> {
    let accel: Vec<Series> = runs
        .iter()
        .map(|(label, r)| Series::new(label.as_str(), r.log.column(0), r.log.column(2)))
        .collect();
    let title = "Seed 000, random road (eq 64): body heave acceleration";
    list.add(
        title,
        plots::time_series(
            &list.stem("seed000_random_body_accel"),
            title,
            "body heave acceleration (m/s²)",
            &accel,
        ),
    )?;
    let cols: Vec<(&str, Vec<f64>)> = runs
        .iter()
        .map(|(l, r)| (l.as_str(), r.log.column(2)))
        .collect();
    let signals: Vec<(&str, &[f64])> = cols.iter().map(|(l, x)| (*l, x.as_slice())).collect();
    let title = "Seed 000, random road: FFT of the body acceleration";
    list.add(
        title,
        plots::spectrum(
            &list.stem("seed000_random_body_accel_fft"),
            title,
            "|body acceleration| (m/s²)",
            &signals,
            rate,
            plots::SPECTRUM_MAX_HZ,
        ),
    )
}

/// Seed 002: passive, PID and MPC on the quarter car, body acceleration on the sine road and
/// its spectrum on the random road.
fn seed002_plots(list: &mut PlotList, root: &Path) -> anyhow::Result<()> {
    let laws = [
        ("passive", None),
        ("PID", Some(("pid", "pid_seed002_loop.toml"))),
        ("MPC", Some(("mpc", "mpc_seed002_table1.toml"))),
    ];
    let runs_on = |scenario: &str| -> Vec<(&'static str, RunResult)> {
        let Ok(sc) = Scenario::load(root.join("configs/scenarios").join(scenario)) else {
            eprintln!("chassis-report: {scenario}: not available");
            return Vec::new();
        };
        laws.par_iter()
            .filter_map(|(label, law)| {
                let cfg = law.map(|(_, c)| root.join("configs/controllers").join(c));
                let name = law.map_or("passive", |(n, _)| n);
                let built = report::suspension::build_law(name, cfg.as_deref(), &sc);
                match built
                    .map_err(|e| e.to_string())
                    .and_then(|mut l| run(&sc, l.as_mut()).map_err(|e| e.to_string()))
                {
                    Ok(r) => Some((*label, r)),
                    Err(e) => {
                        eprintln!(
                            "chassis-report: {scenario}, {label}: {}",
                            markdown::relative(&e, root)
                        );
                        None
                    }
                }
            })
            .collect()
    };
    let sine = runs_on("seed002_sine.toml");
    let accel: Vec<Series> = sine
        .iter()
        .map(|(label, r)| Series::new(*label, r.log.column(0), r.log.column(2)))
        .collect();
    let title = "Seed 002, sine road: body acceleration";
    list.add(
        title,
        plots::time_series(
            &list.stem("seed002_sine_body_accel"),
            title,
            "body acceleration (m/s²)",
            &accel,
        ),
    )?;
    let random = runs_on("seed002_random.toml");
    let cols: Vec<(&str, Vec<f64>)> = random.iter().map(|(l, r)| (*l, r.log.column(2))).collect();
    let signals: Vec<(&str, &[f64])> = cols.iter().map(|(l, x)| (*l, x.as_slice())).collect();
    let rate = random
        .first()
        .map_or(500.0, |(_, r)| r.metrics.loop_rate_hz);
    let title = "Seed 002, random road: FFT of the body acceleration";
    list.add(
        title,
        plots::spectrum(
            &list.stem("seed002_random_body_accel_fft"),
            title,
            "|body acceleration| (m/s²)",
            &signals,
            rate,
            plots::SPECTRUM_MAX_HZ,
        ),
    )
}

// ------------------------------------------------------------------------------ run DIR

/// The actuator ECU's per-step columns of a vecu truth log ([`plant::vecu::ECU_LOG_COLUMNS`]).
#[derive(Debug, Default)]
struct EcuLog {
    /// Fallback state label per step.
    state: Vec<String>,
    /// Heartbeat valid per step.
    heartbeat_ok: Vec<bool>,
    /// Age of the force command in use per step, s.
    command_age_s: Vec<f64>,
}

/// A tick log from the CSV that `TickLog::to_csv` writes, or vecu's `truth.csv` (the same
/// columns, then the actuator ECU's). The static tire loads are the first row's (a run starts
/// at static equilibrium); a corner is present when its static load is not zero.
fn read_truth(path: &Path) -> anyhow::Result<(TickLog, Option<EcuLog>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    let plant_header = TickLog::header();
    let ecu_header = format!("{plant_header},{}", plant::vecu::ECU_LOG_COLUMNS.join(","));
    let with_ecu = if header == ecu_header {
        true
    } else if header == plant_header {
        false
    } else {
        bail!(
            "{}: not a tick log (the header differs from the plant's)",
            path.display()
        );
    };
    let width = LOG_COLUMNS.len() + 4 * LOG_CORNER_COLUMNS.len();
    let expected = width
        + if with_ecu {
            plant::vecu::ECU_LOG_COLUMNS.len()
        } else {
            0
        };
    let mut rows = Vec::new();
    let mut ecu = EcuLog::default();
    for (k, line) in lines.enumerate() {
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != expected {
            bail!(
                "{} line {}: {} values, expected {expected}",
                path.display(),
                k + 2,
                fields.len()
            );
        }
        let bad = || format!("{} line {}", path.display(), k + 2);
        let row: Vec<f64> = fields[..width]
            .iter()
            .map(|x| x.parse())
            .collect::<Result<_, _>>()
            .with_context(bad)?;
        if with_ecu {
            let e = &fields[width..];
            ecu.state.push(e[0].to_string());
            ecu.heartbeat_ok.push(e[1] == "1");
            ecu.command_age_s.push(e[5].parse().with_context(bad)?);
        }
        rows.push(row);
    }
    if rows.len() < 2 {
        bail!("{}: fewer than two rows", path.display());
    }
    let mut log = TickLog {
        rows,
        ..TickLog::default()
    };
    for c in 0..4 {
        let f = log.corner_column("tire_force_n", c)[0];
        log.static_tire_force_n[c] = f;
        log.corner_used[c] = f != 0.0;
    }
    Ok((log, with_ecu.then_some(ecu)))
}

/// The actuator ECU section of a run summary.
fn ecu_section(e: &EcuLog, dt: f64) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let n = e.state.len().max(1);
    let _ = writeln!(
        s,
        "## Actuator ECU\n\n| state | steps | time (s) |\n|---|---|---|"
    );
    let mut states: Vec<&str> = Vec::new();
    for x in &e.state {
        if !states.contains(&x.as_str()) {
            states.push(x);
        }
    }
    for st in states {
        let k = e.state.iter().filter(|x| *x == st).count();
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * dt;
        let _ = writeln!(s, "| {st} | {k} | {} |", braking::fmt_num(t));
    }
    let ok = e.heartbeat_ok.iter().filter(|x| **x).count();
    let mut ages: Vec<f64> = e
        .command_age_s
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    ages.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        ages.get(((ages.len().saturating_sub(1)) as f64 * q).round() as usize)
            .map_or("—".to_string(), |a| braking::fmt_num(a * 1000.0))
    };
    #[allow(clippy::cast_precision_loss)]
    let share = 100.0 * ok as f64 / n as f64;
    let _ = writeln!(
        s,
        "\nHeartbeat valid in {} % of the steps; force-command age p50 {} ms, p99 {} ms, max {} ms.\n",
        braking::fmt_num(share),
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    s
}

fn metric(v: &serde_json::Value, path: &[&str]) -> Option<f64> {
    let mut x = v;
    for p in path {
        x = x.get(p)?;
    }
    x.as_f64()
}

fn run_dir(dir: &Path, svg: bool) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    let (log, ecu) = read_truth(&dir.join("truth.csv"))?;
    let metrics: Option<serde_json::Value> = match std::fs::read_to_string(dir.join("metrics.json"))
    {
        Ok(t) => Some(serde_json::from_str(&t).context("metrics.json")?),
        Err(_) => None,
    };
    let t = log.column(0);
    let dt = t[1] - t[0];
    let rate = 1.0 / dt;
    let mut s = String::new();
    let name = metrics
        .as_ref()
        .and_then(|m| m.get("scenario"))
        .and_then(|x| x.as_str())
        .unwrap_or("recording");
    let _ = writeln!(s, "# Run summary: {name}\n");
    let _ = writeln!(
        s,
        "{} ticks at {:.0} Hz ({:.2} s) from `truth.csv` (true plant states).\n",
        log.rows.len(),
        rate,
        t[t.len() - 1] - t[0] + dt
    );
    match &metrics {
        Some(m) => {
            let text = |k: &str| m.get(k).and_then(|x| x.as_str()).unwrap_or("—").to_string();
            let _ = writeln!(
                s,
                "Vehicle: {}. Controller: {}.\n",
                text("vehicle"),
                text("controller")
            );
            let _ = writeln!(s, "## Ride\n\n| figure | value |\n|---|---|");
            for (label, key) in [
                ("peak body acceleration (m/s²)", "peak_accel_mps2"),
                ("RMS body acceleration (m/s²)", "rms_accel_mps2"),
                ("ISO 2631 Wk-weighted RMS (m/s²)", "weighted_rms_mps2"),
                ("VDV (m/s^1.75)", "vdv_mps175"),
                ("peak body heave (m)", "peak_heave_m"),
            ] {
                let v = metric(m, &["ride", key]).map_or("—".into(), braking::fmt_num);
                let _ = writeln!(s, "| {label} | {v} |");
            }
            let comfort = m
                .get("ride")
                .and_then(|r| r.get("comfort"))
                .and_then(|x| x.as_str())
                .unwrap_or("—");
            let _ = writeln!(s, "| comfort (ISO 2631) | {comfort} |\n");
            if let Some(corners) = m.get("corners").and_then(|c| c.as_array()) {
                let _ = writeln!(
                    s,
                    "## Corners\n\n| corner | peak travel (mm) | RMS travel (mm) | tire-load ratio | peak force (N) |\n|---|---|---|---|---|"
                );
                let names: Vec<&str> = ["FL", "FR", "RL", "RR"]
                    .iter()
                    .zip(log.corner_used)
                    .filter_map(|(n, u)| u.then_some(*n))
                    .collect();
                for (k, c) in corners.iter().enumerate() {
                    let f = |key: &str, scale: f64| {
                        metric(c, &[key]).map_or("—".into(), |x| braking::fmt_num(x * scale))
                    };
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {} |",
                        names.get(k).copied().unwrap_or("?"),
                        f("travel_peak_m", 1000.0),
                        f("travel_rms_m", 1000.0),
                        f("tire_load_ratio", 1.0),
                        f("force_peak_n", 1.0)
                    );
                }
                let _ = writeln!(s);
            }
            if let Some(b) = m.get("braking").filter(|b| !b.is_null()) {
                let g = |k: &str| metric(b, &[k]);
                let _ = writeln!(s, "## Braking\n\n| figure | value |\n|---|---|");
                for (label, key) in [
                    ("initial speed (m/s)", "initial_speed_mps"),
                    ("stopping distance (m)", "stopping_distance_m"),
                    ("stopping time (s)", "stopping_time_s"),
                    ("mean deceleration (m/s²)", "mean_deceleration_mps2"),
                    ("floor v0²/(2·μ·g) (m)", "distance_floor_m"),
                    ("floor / distance", "distance_efficiency"),
                ] {
                    let _ = writeln!(
                        s,
                        "| {label} | {} |",
                        g(key).map_or("—".into(), braking::fmt_num)
                    );
                }
                let lock = b.get("lock_time_s").and_then(|l| l.as_array()).map(|l| {
                    l.iter()
                        .filter_map(serde_json::Value::as_f64)
                        .fold(0.0, f64::max)
                });
                let _ = writeln!(
                    s,
                    "| longest wheel lock (s) | {} |\n",
                    lock.map_or("—".into(), braking::fmt_num)
                );
            }
        }
        None => {
            let _ = writeln!(
                s,
                "No `metrics.json` (the run did not complete); plots from the tick log only.\n"
            );
        }
    }
    if let Some(e) = &ecu {
        s.push_str(&ecu_section(e, dt));
    }
    plots::ensure_font()?;
    let mut list = PlotList {
        dir: dir.join("plots"),
        svg,
        refs: Vec::new(),
    };
    let accel = log.column(2);
    list.add(
        "Body heave acceleration",
        plots::time_series(
            &list.stem("body_accel"),
            &format!("Body heave acceleration — {name}"),
            "body heave acceleration (m/s²)",
            &[Series::new("body", t.clone(), accel.clone())],
        ),
    )?;
    list.add(
        "FFT of the body acceleration",
        plots::spectrum(
            &list.stem("body_accel_fft"),
            &format!("FFT of the body acceleration — {name}"),
            "|body acceleration| (m/s²)",
            &[("body", accel.as_slice())],
            rate,
            plots::SPECTRUM_MAX_HZ.min(rate / 2.0),
        ),
    )?;
    let travel: Vec<Series> = (0..4)
        .filter(|&c| log.corner_used[c])
        .map(|c| {
            Series::new(
                ["FL", "FR", "RL", "RR"][c],
                t.clone(),
                log.corner_column("deflection_m", c)
                    .iter()
                    .map(|x| x * 1000.0)
                    .collect(),
            )
        })
        .collect();
    list.add(
        "Suspension travel",
        plots::time_series(
            &list.stem("suspension_travel"),
            &format!("Suspension travel — {name}"),
            "suspension travel zs − zu (mm)",
            &travel,
        ),
    )?;
    // A stop: the speed falls. The wheel radius is the free-rolling ratio v/ω of the first
    // row (the run starts rolling at constant speed).
    let v = log.column(6);
    let w0 = log.corner_column("wheel_speed_radps", 0)[0];
    if v[0] > 0.5 && v[v.len() - 1] < 0.5 * v[0] && w0 > 0.0 {
        let trace = BrakingTrace::from_log(&log, v[0] / w0);
        list.add(
            "Braking: speeds and slip",
            plots::braking(&list.stem("braking"), &format!("Braking — {name}"), &trace),
        )?;
    }
    if !list.refs.is_empty() {
        let _ = writeln!(s, "## Plots\n");
        for p in &list.refs {
            let _ = writeln!(s, "![{0}](plots/{1})\n", p.caption, p.file);
        }
    }
    std::fs::write(dir.join("REPORT.md"), s)
        .with_context(|| format!("writing {}/REPORT.md", dir.display()))?;
    eprintln!(
        "chassis-report: wrote {0}/REPORT.md and {1} plots in {0}/plots",
        dir.display(),
        list.refs.len()
    );
    Ok(())
}
