//! NN-predictive air-suspension control in the loop: recording training data, training, the law.
//!
//! # What the network controls (seed 000, eqs 15, 18–27, Figure 3)
//!
//! Per corner, the NN-predictive controller drives the air-spring valve command `u_d ∈ [−1, 1]`
//! (+ fills the bellows from the supply, − exhausts; the plant's two-path valve) so that the
//! suspension deflection `d = zs − zu` follows the desired track `r` of the IT2 fuzzy
//! supervisor's suspension system (Table 2a; inputs `d`, `ḋ`; [`controllers::fuzzy`]). The
//! seed's NARX predicts `(Zs − Zw)(T+1)` (eq 18) and its cost (eq 24) is the deflection error
//! to the track `R`, so the output is the deflection, read from the ride-height sensor
//! (RIDE_HEIGHT, the frame a controller on the bus has). One network per corner (front and
//! rear corners differ in mass, area and pressure); the corners interact through the body, which
//! each corner's model sees only through its own measured deflection. With `reference =
//! { constant_m = … }` the track is a constant instead (for comparisons).
//!
//! # Sampling
//!
//! The seed identifies at 0.1 s (MATLAB's default) with `N2` 90 — a 9 s horizon, longer than
//! its 7 s bump record and far slower than the ≈1 Hz body and ≈10 Hz wheel modes. Here the
//! network and the controller run at `sample_period_s` (a whole number of loop periods; the
//! committed file uses 0.01 s, so `N2` 90 spans 0.9 s ≈ one body period and `Nu` 20 0.2 s).
//! Recording, training and the law sample identically: at each sample `k` the latest
//! ride-height frame gives `y(k)`, the command `u(k)` is computed and held over the sample.
//!
//! # Excitation for identification (`record`)
//!
//! Amplitude-modulated pseudo-random steps per corner, independent streams: a level drawn
//! uniformly in `[−a, a]` is held for a random time in `[hold_min_s, hold_max_s]`; the
//! envelope `a` is redrawn uniformly in `[amplitude_min, amplitude_max]` every
//! `envelope_period_s`. The valve integrates (it changes the air mass), so a weak ride-height
//! feedback `−levelling_gain_per_m · d̄` (d̄ the deflection low-passed with
//! `levelling_filter_s`) is added to keep the corner near its design height; the sum is clipped
//! to `[−1, 1]`. The run repeats the scenario in episodes of its own duration, each from rest
//! with a full supply reservoir (the supply has no compressor, so one long run would slowly
//! drain it and change the valve's gain); no training row spans two episodes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use chassis_can::messages::AnyMessage;
use controllers::Controller;
use controllers::fuzzy::{FuzzySupervisorConfig, It2Fis, It2Input};
use controllers::nn::{
    CornerNetwork, LmConfig, Narx, NnWeightsFile, Nnpc, NnpcConfig, NnpcInput, NnpcOutput,
    NnpcState, Sequence, SplitMix64, TrainResult,
};
use plant::params::VehicleParams;
use plant::scenario::{Commands, ControlLaw, Runner, Scenario, SensorFrames};
use serde::Deserialize;

use crate::Error;

/// Corner names in array order.
pub const CORNERS: [&str; 4] = ["fl", "fr", "rl", "rr"];

/// Where the desired track comes from.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum ReferenceConfig {
    /// The suspension system of the IT2 fuzzy supervisor file (relative to the controller
    /// file): `r = track(d, ḋ)`.
    FuzzySupervisor(PathBuf),
    /// A constant desired deflection, m.
    ConstantM(f64),
}

/// Excitation of the valve commands while recording (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationConfig {
    /// Smallest envelope amplitude, valve command.
    pub amplitude_min: f64,
    /// Largest envelope amplitude, valve command.
    pub amplitude_max: f64,
    /// Envelope redraw period, s.
    pub envelope_period_s: f64,
    /// Shortest level hold, s.
    pub hold_min_s: f64,
    /// Longest level hold, s.
    pub hold_max_s: f64,
    /// Ride-height feedback, valve command per m of filtered deflection.
    pub levelling_gain_per_m: f64,
    /// Time constant of the deflection filter of that feedback, s.
    pub levelling_filter_s: f64,
    /// The feedback's target deflection is redrawn uniformly in `±target_range_m` every
    /// `envelope_period_s`, so the data cover compression and extension, m.
    pub target_range_m: f64,
}

/// The NN-predictive controller file (`configs/controllers/nnpc_*.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NnControllerFile {
    /// Weights (JSON), relative to this file.
    pub weights: PathBuf,
    /// Sample period of the network and the controller, s (a whole number of loop periods).
    pub sample_period_s: f64,
    /// The desired track.
    pub reference: ReferenceConfig,
    /// The optimiser.
    pub nnpc: NnpcConfig,
    /// Recording.
    pub excitation: ExcitationConfig,
    /// Training.
    pub training: LmConfig,
}

fn cfg_err(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::LawConfig(format!("{}: {what}", path.display()))
}

/// Reads a controller file.
///
/// # Errors
/// Unreadable or malformed file.
pub fn load_controller_file(path: &Path) -> Result<NnControllerFile, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let f: NnControllerFile = toml::from_str(&text).map_err(|source| Error::Parse {
        path: path.to_path_buf(),
        source,
    })?;
    if !(f.sample_period_s.is_finite() && f.sample_period_s > 0.0) {
        return Err(cfg_err(path, "sample_period_s: must be finite and > 0 s"));
    }
    let e = &f.excitation;
    let ok = e.amplitude_min >= 0.0
        && e.amplitude_min <= e.amplitude_max
        && e.amplitude_max <= 1.0
        && e.envelope_period_s > 0.0
        && e.hold_min_s > 0.0
        && e.hold_min_s <= e.hold_max_s
        && e.hold_max_s.is_finite()
        && e.levelling_gain_per_m.is_finite()
        && e.levelling_gain_per_m >= 0.0
        && e.levelling_filter_s.is_finite()
        && e.levelling_filter_s >= 0.0
        && e.target_range_m.is_finite()
        && e.target_range_m >= 0.0;
    if !ok {
        return Err(cfg_err(
            path,
            "excitation: need 0 <= amplitude_min <= amplitude_max <= 1, periods > 0, \
             hold_min_s <= hold_max_s, levelling gain and filter >= 0",
        ));
    }
    Ok(f)
}

/// Reads a weights file (JSON), naming the file on error.
///
/// # Errors
/// Unreadable or malformed file.
pub fn load_weights(path: &Path) -> Result<NnWeightsFile, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| cfg_err(path, e))
}

/// Writes a weights file (pretty JSON).
///
/// # Errors
/// The file cannot be written.
pub fn save_weights(path: &Path, w: &NnWeightsFile) -> Result<(), Error> {
    let text = serde_json::to_string_pretty(w).map_err(|e| cfg_err(path, e))?;
    std::fs::write(path, text + "\n").map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Loop ticks per sample, checked to be whole.
fn sample_ratio(sample_period_s: f64, loop_dt: f64) -> Option<usize> {
    let r = (sample_period_s / loop_dt).round();
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    ((r >= 1.0) && ((r * loop_dt - sample_period_s).abs() < 1e-9)).then_some(r as usize)
}

fn air_vehicle(scenario: &Scenario) -> Result<(), Error> {
    if !matches!(scenario.vehicle, VehicleParams::FullAirBraking(_)) {
        return Err(Error::VehicleLacks(
            "the NN-predictive law drives air-spring valves (model = \"full_air_braking\")",
        ));
    }
    if scenario.file.conventional_springs {
        return Err(Error::VehicleLacks(
            "the NN-predictive law needs the air springs (conventional_springs = false)",
        ));
    }
    Ok(())
}

/// Latest deflection per corner from the ride-height frame.
fn deflection(frames: &SensorFrames) -> Option<[f64; 4]> {
    match frames.latest[1] {
        Some(AnyMessage::RideHeight(h)) => Some([
            h.ride_height_fl,
            h.ride_height_fr,
            h.ride_height_rl,
            h.ride_height_rr,
        ]),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------
// Recording
// ---------------------------------------------------------------------------------------

/// One sample of a recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordRow {
    /// Episode index.
    pub episode: usize,
    /// Time within the episode, s.
    pub t_s: f64,
    /// Valve command applied over this sample, per corner.
    pub u: [f64; 4],
    /// Measured deflection at this sample, per corner, m.
    pub y: [f64; 4],
}

/// A recorded data set.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Sample period, s.
    pub sample_period_s: f64,
    /// The samples.
    pub rows: Vec<RecordRow>,
}

impl Recording {
    /// CSV: a `# sample_period_s = …` line, a header, one row per sample.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = format!("# sample_period_s = {}\n", self.sample_period_s);
        s.push_str("episode,t_s");
        for c in CORNERS {
            let _ = write!(s, ",u_{c}");
        }
        for c in CORNERS {
            let _ = write!(s, ",y_{c}");
        }
        s.push('\n');
        for r in &self.rows {
            let _ = write!(s, "{},{}", r.episode, r.t_s);
            for v in r.u.iter().chain(&r.y) {
                let _ = write!(s, ",{v}");
            }
            s.push('\n');
        }
        s
    }

    /// Parses [`Recording::to_csv`]'s format.
    ///
    /// # Errors
    /// A message naming the line at fault.
    pub fn from_csv(text: &str) -> Result<Self, String> {
        let mut period = None;
        let mut rows = Vec::new();
        let mut header = false;
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(rest) = line.strip_prefix('#') {
                if let Some(v) = rest.trim().strip_prefix("sample_period_s =") {
                    period = Some(
                        v.trim()
                            .parse::<f64>()
                            .map_err(|e| format!("line {}: sample_period_s: {e}", n + 1))?,
                    );
                }
                continue;
            }
            if !header {
                if !line.starts_with("episode,t_s") {
                    return Err(format!("line {}: expected the header episode,t_s,…", n + 1));
                }
                header = true;
                continue;
            }
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 10 {
                return Err(format!(
                    "line {}: expected 10 fields, got {}",
                    n + 1,
                    f.len()
                ));
            }
            let num = |i: usize| {
                f[i].trim()
                    .parse::<f64>()
                    .map_err(|e| format!("line {}: field {}: {e}", n + 1, i + 1))
            };
            let episode = f[0]
                .trim()
                .parse::<usize>()
                .map_err(|e| format!("line {}: episode: {e}", n + 1))?;
            let mut r = RecordRow {
                episode,
                t_s: num(1)?,
                u: [0.0; 4],
                y: [0.0; 4],
            };
            for c in 0..4 {
                r.u[c] = num(2 + c)?;
                r.y[c] = num(6 + c)?;
            }
            rows.push(r);
        }
        let sample_period_s = period.ok_or("missing the '# sample_period_s = …' line")?;
        Ok(Self {
            sample_period_s,
            rows,
        })
    }

    /// Reads a CSV file, naming it on error.
    ///
    /// # Errors
    /// Unreadable or malformed file.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_csv(&text).map_err(|e| cfg_err(path, e))
    }

    /// One corner's episodes as training sequences.
    #[must_use]
    pub fn sequences(&self, corner: usize) -> Vec<Sequence> {
        let mut out: Vec<Sequence> = Vec::new();
        let mut current = None;
        for r in &self.rows {
            if current != Some(r.episode) {
                out.push(Sequence::default());
                current = Some(r.episode);
            }
            if let Some(s) = out.last_mut() {
                s.u.push(r.u[corner]);
                s.y.push(r.y[corner]);
            }
        }
        out
    }
}

/// The excitation generator of one corner.
#[derive(Debug, Clone)]
struct Exciter {
    rng: SplitMix64,
    level: f64,
    amplitude: f64,
    target: f64,
    next_level_s: f64,
    next_envelope_s: f64,
    filtered: f64,
    primed: bool,
}

impl Exciter {
    fn new(seed: u64) -> Self {
        Self {
            rng: SplitMix64::new(seed),
            level: 0.0,
            amplitude: 0.0,
            target: 0.0,
            next_level_s: 0.0,
            next_envelope_s: 0.0,
            filtered: 0.0,
            primed: false,
        }
    }

    fn command(&mut self, e: &ExcitationConfig, t: f64, d: f64, dt: f64) -> f64 {
        if t + 1e-12 >= self.next_envelope_s {
            self.amplitude = self.rng.range(e.amplitude_min, e.amplitude_max);
            self.target = self.rng.range(-e.target_range_m, e.target_range_m);
            self.next_envelope_s += e.envelope_period_s;
        }
        if t + 1e-12 >= self.next_level_s {
            self.level = self.rng.range(-1.0, 1.0);
            self.next_level_s = t + self.rng.range(e.hold_min_s, e.hold_max_s);
        }
        if self.primed {
            let a = if e.levelling_filter_s > 0.0 {
                1.0 - (-dt / e.levelling_filter_s).exp()
            } else {
                1.0
            };
            self.filtered += a * (d - self.filtered);
        } else {
            self.filtered = d;
            self.primed = true;
        }
        (self.amplitude * self.level - e.levelling_gain_per_m * (self.filtered - self.target))
            .clamp(-1.0, 1.0)
    }
}

/// Records valve-command/deflection samples on `scenario`'s air car for `seconds` (in
/// episodes of the scenario's duration), with the excitation of `cfg`.
///
/// # Errors
/// A vehicle without air springs, a sample period that is not a whole number of loop
/// periods, or a plant error.
pub fn record(
    scenario: &Scenario,
    cfg: &NnControllerFile,
    seconds: f64,
    seed: u64,
) -> Result<Recording, Error> {
    air_vehicle(scenario)?;
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(Error::LawConfig("record: seconds must be > 0".into()));
    }
    let ts = cfg.sample_period_s;
    let loop_dt = 1.0 / scenario.file.loop_rate_hz;
    let ratio = sample_ratio(ts, loop_dt).ok_or_else(|| {
        Error::LawConfig(format!(
            "sample_period_s {ts} s is not a whole number of loop periods ({loop_dt} s)"
        ))
    })?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let total = (seconds / ts).round() as usize;
    let mut rows = Vec::with_capacity(total);
    let mut episode = 0;
    while rows.len() < total {
        let mut runner =
            Runner::new(scenario, false).map_err(|e| Error::LawConfig(e.to_string()))?;
        let mut ex: Vec<Exciter> = (0..4u64)
            .map(|c| Exciter::new(seed ^ (0x1000 * (episode as u64 + 1) + c)))
            .collect();
        let mut frames = SensorFrames::default();
        let mut cmd = Commands::default();
        while !runner.done() && rows.len() < total {
            runner.sense(&mut frames);
            if runner.tick().is_multiple_of(ratio) {
                let d = deflection(&frames).unwrap_or([0.0; 4]);
                let t = runner.time();
                for c in 0..4 {
                    cmd.valve[c] = ex[c].command(&cfg.excitation, t, d[c], ts);
                }
                // What the actuator receives (the bus quantises the command).
                let sent = cmd.quantised();
                rows.push(RecordRow {
                    episode,
                    t_s: t,
                    u: sent.valve,
                    y: d,
                });
            }
            runner.apply(&cmd);
            runner.advance();
        }
        episode += 1;
    }
    Ok(Recording {
        sample_period_s: ts,
        rows,
    })
}

// ---------------------------------------------------------------------------------------
// Training
// ---------------------------------------------------------------------------------------

/// Trains one network per corner on `rec` (corners in parallel threads).
///
/// # Errors
/// A training configuration or data error, naming the corner.
pub fn train(rec: &Recording, cfg: &LmConfig) -> Result<NnWeightsFile, Error> {
    let results: Vec<Result<TrainResult, String>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..4)
            .map(|c| {
                let seqs = rec.sequences(c);
                let cfg = LmConfig {
                    seed: cfg.seed.wrapping_add(c as u64),
                    ..*cfg
                };
                s.spawn(move || {
                    controllers::nn::train(&seqs, &cfg).map_err(|e| format!("{}: {e}", CORNERS[c]))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("training thread panicked".into()))
            })
            .collect()
    });
    let mut corners = Vec::with_capacity(4);
    for (c, r) in results.into_iter().enumerate() {
        let r = r.map_err(Error::LawConfig)?;
        corners.push(CornerNetwork {
            corner: CORNERS[c].to_string(),
            training_nmse: r.training_nmse,
            validation_nmse: r.validation_nmse,
            persistence_validation_nmse: r.persistence_validation_nmse,
            epochs: r.epochs,
            stop: r.stop,
            network: r.network.weights(),
        });
    }
    Ok(NnWeightsFile {
        sample_period_s: rec.sample_period_s,
        output: "suspension deflection zs - zu from the ride-height sensor, m (positive extension)"
            .into(),
        input: "air-valve command, -1 (exhaust) .. 1 (fill)".into(),
        corners,
    })
}

// ---------------------------------------------------------------------------------------
// The law
// ---------------------------------------------------------------------------------------

enum Reference {
    Fuzzy(Box<It2Fis>),
    Constant(f64),
}

impl std::fmt::Debug for Reference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Fuzzy(_) => f.write_str("Fuzzy"),
            Self::Constant(c) => write!(f, "Constant({c})"),
        }
    }
}

/// Seed 000's NN-predictive control of the four air-spring valves, as a
/// [`plant::scenario::ControlLaw`]. It sets only the valve commands (actuator forces 0, ABS
/// commands at their defaults), so another law can supply the brakes.
#[derive(Debug)]
pub struct NnAirLaw {
    controllers: Vec<Nnpc<Narx>>,
    states: Vec<NnpcState>,
    reference: Reference,
    sample_period_s: f64,
    ratio: usize,
    tick: usize,
    valve: [f64; 4],
    previous_d: [f64; 4],
    primed: bool,
    last: [NnpcOutput; 4],
    last_reference: [f64; 4],
}

impl NnAirLaw {
    /// From a controller file (`configs/controllers/nnpc_*.toml`) for `scenario` (its loop
    /// rate and vehicle).
    ///
    /// # Errors
    /// Unreadable or invalid files, a vehicle without air springs, a sample period that is not
    /// a whole number of loop periods or differs from the weights'.
    pub fn from_config(path: &Path, scenario: &Scenario) -> Result<Self, Error> {
        let file = load_controller_file(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let weights_path = base.join(&file.weights);
        let weights = load_weights(&weights_path)?;
        let reference = match &file.reference {
            ReferenceConfig::FuzzySupervisor(p) => {
                let fp = base.join(p);
                let text = std::fs::read_to_string(&fp).map_err(|source| Error::Io {
                    path: fp.clone(),
                    source,
                })?;
                let c: FuzzySupervisorConfig =
                    toml::from_str(&text).map_err(|source| Error::Parse {
                        path: fp.clone(),
                        source,
                    })?;
                Reference::Fuzzy(Box::new(
                    It2Fis::new(c.suspension).map_err(|e| cfg_err(&fp, e))?,
                ))
            }
            ReferenceConfig::ConstantM(r) if r.is_finite() => Reference::Constant(*r),
            ReferenceConfig::ConstantM(_) => {
                return Err(cfg_err(path, "reference.constant_m: must be finite"));
            }
        };
        Self::new(&file, &weights, &weights_path, reference, scenario).map_err(|e| match e {
            Error::LawConfig(m) => cfg_err(path, m),
            other => other,
        })
    }

    fn new(
        file: &NnControllerFile,
        weights: &NnWeightsFile,
        weights_path: &Path,
        reference: Reference,
        scenario: &Scenario,
    ) -> Result<Self, Error> {
        air_vehicle(scenario)?;
        let ts = file.sample_period_s;
        if (weights.sample_period_s - ts).abs() > 1e-12 {
            return Err(Error::LawConfig(format!(
                "sample_period_s {ts} s differs from the weights' {} s ({})",
                weights.sample_period_s,
                weights_path.display()
            )));
        }
        let loop_dt = 1.0 / scenario.file.loop_rate_hz;
        let ratio = sample_ratio(ts, loop_dt).ok_or_else(|| {
            Error::LawConfig(format!(
                "sample_period_s {ts} s is not a whole number of loop periods ({loop_dt} s)"
            ))
        })?;
        if weights.corners.len() != 4 {
            return Err(cfg_err(
                weights_path,
                "needs four corner networks (fl, fr, rl, rr)",
            ));
        }
        let mut controllers = Vec::with_capacity(4);
        for (c, cn) in weights.corners.iter().enumerate() {
            if cn.corner != CORNERS[c] {
                return Err(cfg_err(
                    weights_path,
                    format!("corner {c} is {:?}, expected {:?}", cn.corner, CORNERS[c]),
                ));
            }
            let net = Narx::new(&cn.network)
                .map_err(|e| cfg_err(weights_path, format!("{}: {e}", cn.corner)))?;
            controllers
                .push(Nnpc::new(file.nnpc, net).map_err(|e| Error::LawConfig(e.to_string()))?);
        }
        let states = controllers.iter().map(Controller::new_state).collect();
        Ok(Self {
            controllers,
            states,
            reference,
            sample_period_s: ts,
            ratio,
            tick: 0,
            valve: [0.0; 4],
            previous_d: [0.0; 4],
            primed: false,
            last: [NnpcOutput::default(); 4],
            last_reference: [0.0; 4],
        })
    }

    /// The optimiser outputs of the last sample, per corner.
    #[must_use]
    pub fn last_outputs(&self) -> &[NnpcOutput; 4] {
        &self.last
    }

    /// The desired deflections of the last sample, per corner, m.
    #[must_use]
    pub fn last_reference(&self) -> [f64; 4] {
        self.last_reference
    }

    /// The predicted deflection track of a corner's last plan, m.
    #[must_use]
    pub fn predicted_track(&self, corner: usize) -> &[f64] {
        self.states[corner].predicted_track()
    }

    /// Sample period of the controller, s.
    #[must_use]
    pub fn sample_period_s(&self) -> f64 {
        self.sample_period_s
    }
}

impl ControlLaw for NnAirLaw {
    fn name(&self) -> &str {
        "NN predictive (air valves)"
    }

    #[allow(clippy::needless_range_loop)]
    fn step(&mut self, _t: f64, frames: &SensorFrames, _dt: f64) -> Commands {
        if self.tick.is_multiple_of(self.ratio)
            && let Some(d) = deflection(frames)
        {
            let ts = self.sample_period_s;
            for c in 0..4 {
                let rate = if self.primed {
                    (d[c] - self.previous_d[c]) / ts
                } else {
                    0.0
                };
                let r = match &self.reference {
                    Reference::Fuzzy(f) => f.evaluate(&It2Input { value: d[c], rate }).track,
                    Reference::Constant(r) => *r,
                };
                let out = self.controllers[c].step(
                    &mut self.states[c],
                    &NnpcInput {
                        measurement: d[c],
                        reference: r,
                    },
                    ts,
                );
                self.valve[c] = out.u;
                self.last[c] = out;
                self.last_reference[c] = r;
            }
            self.previous_d = d;
            self.primed = true;
        }
        self.tick += 1;
        Commands {
            valve: self.valve,
            ..Commands::default()
        }
    }
}
