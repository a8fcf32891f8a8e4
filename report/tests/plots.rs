//! Plots: every kind is rendered from real runs into the test's target directory; the PNGs
//! decode to the plot size and the SVGs carry the title and axis labels as text.

use std::path::{Path, PathBuf};

use plant::road::Speed;
use plant::scenario::{ControlLaw, Passive, Scenario, SurfaceName, run};
use report::Error;
use report::laws::{AbsPidLaw, RuleAbsLaw};
use report::plots::{self, PLOT_SIZE, Series, StopBar, run_plots, stopping_bars, surface_label};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn out_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("plots")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(root().join("configs/scenarios").join(name)).unwrap()
}

/// Decodes a PNG fully and returns its size.
fn png_size(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    // Not blank: a plot has dark (text, axes) and white (background) pixels.
    let px = &buf[..info.buffer_size()];
    assert!(
        px.iter().any(|&b| b < 64),
        "{}: no dark pixels",
        path.display()
    );
    assert!(px.contains(&255), "{}: no white", path.display());
    (info.width, info.height)
}

/// Asserts `<stem>.png` decodes to the plot size and `<stem>.svg` contains every text.
fn check(stem: &Path, texts: &[&str]) {
    let png = stem.with_extension("png");
    assert_eq!(png_size(&png), PLOT_SIZE, "{}", png.display());
    let svg_path = stem.with_extension("svg");
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    assert!(svg.starts_with("<svg"), "{}", svg_path.display());
    let found = svg_texts(&svg);
    for t in texts {
        assert!(
            found.iter().any(|f| f == t),
            "{}: no text {t:?} in {found:?}",
            svg_path.display()
        );
    }
}

/// The contents of the SVG's `<text>` elements, trimmed.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|s| {
            let body = &s[s.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_string())
        })
        .collect()
}

fn abs_pid(sc: &Scenario) -> Box<dyn ControlLaw> {
    Box::new(
        AbsPidLaw::new(
            &root().join("configs/controllers/abs_pid_seed000.toml"),
            &sc.vehicle,
        )
        .unwrap(),
    )
}

fn abs_rule(sc: &Scenario) -> Box<dyn ControlLaw> {
    Box::new(
        RuleAbsLaw::new(
            &root().join("configs/controllers/abs_rule_based.toml"),
            &sc.vehicle,
        )
        .unwrap(),
    )
}

#[test]
fn standard_ride_plots_of_a_bump() {
    let sc = scenario("seed001_quarter_bump.toml");
    let fast = run(&sc, &mut Passive).unwrap();
    let mut slow_sc = sc.clone();
    slow_sc.road.speed = Speed::Mps(10.0);
    let slow = run(&slow_sc, &mut Passive).unwrap();
    let dir = out_dir("quarter_bump");
    let files = run_plots(
        &dir,
        &sc,
        &[("passive, 20 m/s", &fast), ("passive, 10 m/s", &slow)],
    )
    .unwrap();
    // Passive: no actuator force, so no actuator plot; four plots × PNG + SVG.
    assert_eq!(files.len(), 8, "{files:?}");
    assert!(files.iter().all(|f| f.is_file()));
    let name = &sc.file.name;
    let legend = ["passive, 20 m/s", "passive, 10 m/s"];
    check(
        &dir.join("body_accel"),
        &[
            &format!("Body acceleration — {name}"),
            "time (s)",
            "body heave acceleration (m/s²)",
            legend[0],
            legend[1],
        ],
    );
    check(
        &dir.join("suspension_travel"),
        &["time (s)", "suspension travel zs − zu (mm)", legend[0]],
    );
    check(
        &dir.join("tire_load_ratio"),
        &["time (s)", "tire-load ratio (F − F_static)/F_static (–)"],
    );
    check(
        &dir.join("body_accel_fft"),
        &[
            &format!("Body acceleration spectrum — {name}"),
            "frequency (Hz)",
            "FFT amplitude of body acceleration (m/s²)",
            legend[1],
        ],
    );
    assert!(!dir.join("actuator_force.png").exists());
}

#[test]
fn actuator_force_is_plotted_when_a_run_applies_force() {
    // A fixed 500 N actuator force from 1 s: enough to exercise the plot against passive.
    struct Constant;
    impl ControlLaw for Constant {
        fn name(&self) -> &str {
            "constant 500 N"
        }
        fn step(
            &mut self,
            t: f64,
            _frames: &plant::scenario::SensorFrames,
            _dt: f64,
        ) -> plant::scenario::Commands {
            plant::scenario::Commands {
                force_n: [if t >= 1.0 { 500.0 } else { 0.0 }; 4],
                ..Default::default()
            }
        }
    }
    let mut sc = scenario("seed001_quarter_bump.toml");
    sc.file.duration_s = 4.0;
    let p = run(&sc, &mut Passive).unwrap();
    let c = run(&sc, &mut Constant).unwrap();
    let dir = out_dir("actuator");
    let files = run_plots(&dir, &sc, &[("passive", &p), ("constant 500 N", &c)]).unwrap();
    assert_eq!(files.len(), 10);
    check(
        &dir.join("actuator_force"),
        &[
            "time (s)",
            "actuator force (N)",
            "constant 500 N",
            "passive",
        ],
    );
}

#[test]
fn braking_plots_and_stopping_bars() {
    let sc = scenario("seed000_braking_wet_asphalt.toml");
    let p = run(&sc, &mut Passive).unwrap();
    let a = run(&sc, abs_pid(&sc).as_mut()).unwrap();
    let dir = out_dir("braking_wet");
    let files = run_plots(&dir, &sc, &[("no ABS", &p), ("ABS PID", &a)]).unwrap();
    for stem in ["braking_no_abs", "braking_abs_pid", "stopping_distance"] {
        assert!(files.contains(&dir.join(format!("{stem}.png"))), "{stem}");
    }
    check(
        &dir.join("braking_abs_pid"),
        &[
            &format!("Braking, ABS PID — {}", sc.file.name),
            "speed (m/s)",
            "slip (–)",
            "time (s)",
            "vehicle",
            "wheel FL (ω·R)",
            "wheel RR",
        ],
    );
    check(
        &dir.join("stopping_distance"),
        &[
            "stopping distance (m)",
            "surface",
            "wet asphalt",
            "floor v0²/(2·μ·g)",
            "no ABS",
            "ABS PID",
        ],
    );
}

#[test]
fn stopping_bars_per_surface_and_configuration() {
    let mut bars = Vec::new();
    for s in ["dry_asphalt", "wet_asphalt", "wet_earth", "snow"] {
        let sc = scenario(&format!("seed000_braking_{s}.toml"));
        let surface = surface_label(sc.file.surface);
        for (name, mut law) in [
            ("no ABS", Box::new(Passive) as Box<dyn ControlLaw>),
            ("ABS PID", abs_pid(&sc)),
            ("ABS rule-based", abs_rule(&sc)),
        ] {
            let r = run(&sc, law.as_mut()).unwrap();
            bars.push(StopBar::from_summary(
                surface,
                name,
                r.metrics.braking.as_ref().unwrap(),
            ));
        }
    }
    assert_eq!(bars.len(), 12);
    let dir = out_dir("stopping");
    let files = stopping_bars(
        &dir.join("stopping_distance"),
        "Stopping distance from 21.6 m/s, seed 000",
        &bars,
    )
    .unwrap();
    assert_eq!(files.len(), 2);
    let mut texts = vec![
        "Stopping distance from 21.6 m/s, seed 000",
        "stopping distance (m)",
        "floor v0²/(2·μ·g)",
        "ABS rule-based",
    ];
    texts.extend(
        [
            SurfaceName::DryAsphalt,
            SurfaceName::WetAsphalt,
            SurfaceName::WetEarth,
            SurfaceName::Snow,
        ]
        .map(surface_label),
    );
    let values: Vec<String> = bars
        .iter()
        .map(|b| format!("{:.1}", b.distance_m))
        .collect();
    texts.extend(values.iter().map(String::as_str));
    check(&dir.join("stopping_distance"), &texts);
}

#[test]
fn spectrum_axis_spans_zero_to_the_limit() {
    // 1.2 Hz and 10.4 Hz tones (on bins of a 10 s record at 500 Hz), amplitudes 1 and 0.3.
    let fs = 500.0;
    #[allow(clippy::cast_precision_loss)]
    let x: Vec<f64> = (0..5000)
        .map(|i| {
            let t = i as f64 / fs;
            (std::f64::consts::TAU * 1.2 * t).sin() + 0.3 * (std::f64::consts::TAU * 10.4 * t).sin()
        })
        .collect();
    let dir = out_dir("spectrum");
    let files = plots::spectrum(
        &dir.join("tones"),
        "Two tones",
        "amplitude (m/s²)",
        &[("tones", &x)],
        fs,
        20.0,
    )
    .unwrap();
    assert_eq!(files.len(), 2);
    check(
        &dir.join("tones"),
        &["Two tones", "frequency (Hz)", "amplitude (m/s²)", "tones"],
    );
    // The axis is 0–20 Hz: the tick labels include 0 and 20 but nothing beyond.
    let texts = svg_texts(&std::fs::read_to_string(dir.join("tones.svg")).unwrap());
    let ticks: Vec<f64> = texts.iter().filter_map(|t| t.parse().ok()).collect();
    assert!(ticks.contains(&0.0) && ticks.contains(&20.0), "{texts:?}");
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let dir = out_dir("errors");
    let e = plots::time_series(
        &dir.join("x"),
        "t",
        "y (m)",
        &[Series::new("short", vec![0.0, 1.0], vec![0.0])],
    )
    .unwrap_err();
    assert!(matches!(e, Error::LengthMismatch { ref label, .. } if label == "short"));
    let e = plots::time_series(
        &dir.join("x"),
        "nothing here",
        "y (m)",
        &[Series::new("nan", vec![0.0], vec![f64::NAN])],
    )
    .unwrap_err();
    assert!(e.to_string().contains("nothing here"), "{e}");
    let e = stopping_bars(&dir.join("b"), "no bars", &[]).unwrap_err();
    assert!(matches!(e, Error::NoData { .. }));
    assert!(!dir.join("x.png").exists());
}

/// Run in a child process with the font variable pointing at a missing file (the font is
/// registered once per process, so the parent cannot test this itself).
#[test]
#[ignore = "run by missing_font_names_the_package in a child process"]
fn missing_font_child() {
    let e = plots::time_series(
        &out_dir("font").join("x"),
        "t",
        "y",
        &[Series::new("a", vec![0.0, 1.0], vec![0.0, 1.0])],
    )
    .unwrap_err();
    println!("ERROR: {e}");
}

#[test]
fn missing_font_names_the_package() {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "missing_font_child", "--ignored", "--nocapture"])
        .env(plots::FONT_ENV, "/nonexistent/NoSuchFont.ttf")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains("ERROR: plot font /nonexistent/NoSuchFont.ttf")
            && stdout.contains("fonts-dejavu-core"),
        "{stdout}"
    );
}
