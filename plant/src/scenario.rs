//! Scenarios and the in-process closed-loop runner.
//!
//! A scenario file (TOML, `configs/scenarios/*.toml`) names a vehicle file, a road file, the
//! surface, an optional braking event, the duration and loop rate, the controller, and sensor
//! and bus faults. [`run`] simulates it without CAN: every loop tick the sensors are sampled on
//! their DBC cycle times (quantised as on the bus), the control law runs, its commands are
//! quantised through the command messages of the DBC, and the plant advances one loop period at
//! its internal step. The result is a tick log of true states (not sensor readings) and the
//! metrics computed from it with [`crate::metrics`].
//!
//! Bus faults (drop, delay, duplicate, corrupt CRC/counter) act on CAN frames: they are part of
//! the format so one file drives both this runner and the virtual ECU, but only the virtual ECU
//! applies them; [`run`] records them as not applicable in-process.

use std::path::{Path, PathBuf};

use chassis_can::messages::{AbsCmd, ActuatorForceCmd, AirValveCmd, AnyMessage};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::integrate::Stepper;
use crate::metrics::{self, BrakingSpec, LockCriterion, MetricsError};
use crate::models::{
    AirBrakingCar, FullCar, HalfCar, HydraulicQuarterCar, Input, Model, NonlinearQuarterCar,
    Outputs, QuarterCar, SpringKind, Surface,
};
use crate::params::{LoadError, ParamError, VehicleParams, load_vehicle};
use crate::road::{Road, RoadConfig, RoadError, Wheel};
use crate::sensors::{SENSOR_MESSAGES, SensorConfig, SensorConfigError, Sensors};

/// Longest internal integration step for models that do not set their own, s.
const DEFAULT_MAX_STEP_S: f64 = 1e-3;

/// Surface names as written in scenario files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceName {
    /// Dry asphalt or concrete.
    #[default]
    DryAsphalt,
    /// Wet asphalt.
    WetAsphalt,
    /// Wet earth.
    WetEarth,
    /// Hard-packed snow.
    Snow,
}

impl SurfaceName {
    /// The model's surface.
    #[must_use]
    pub fn surface(self) -> Surface {
        match self {
            Self::DryAsphalt => Surface::DryAsphalt,
            Self::WetAsphalt => Surface::WetAsphalt,
            Self::WetEarth => Surface::WetEarth,
            Self::Snow => Surface::Snow,
        }
    }
}

/// A braking event: the driver's master-cylinder pressure ramps up and is held.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BrakingEvent {
    /// When the driver starts braking, s.
    pub start_s: f64,
    /// Held master-cylinder pressure, kPa gauge.
    pub driver_pressure_kpa: f64,
    /// Linear ramp time from 0 to the held pressure, s.
    pub ramp_s: f64,
    /// Vehicle speed at t = 0, m/s.
    pub initial_speed_mps: f64,
}

impl BrakingEvent {
    /// Driver demand at time `t`, Pa.
    #[must_use]
    pub fn demand_pa(&self, t: f64) -> f64 {
        if t < self.start_s {
            0.0
        } else if self.ramp_s > 0.0 && t < self.start_s + self.ramp_s {
            self.driver_pressure_kpa * 1000.0 * (t - self.start_s) / self.ramp_s
        } else {
            self.driver_pressure_kpa * 1000.0
        }
    }
}

/// Kinds of fault injected on the bus (applied by the virtual ECU).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BusFaultKind {
    /// Frames of the message are not sent.
    Drop,
    /// Frames are sent late by `delay_s`.
    Delay,
    /// Every frame is sent twice.
    Duplicate,
    /// Frames carry a wrong CRC.
    CorruptCrc,
    /// Frames carry a wrong counter.
    CorruptCounter,
    /// Frames repeat the content (counter and CRC included) of the fault's first frame.
    Freeze,
    /// The message stops.
    Stop,
    /// The virtual ECU stops sending anything.
    Silent,
    /// Every genuine frame goes out unchanged, followed by non-genuine ones carrying wild
    /// values: a repeated counter, counters jumping ahead (+5, +6) and going back (−1, then
    /// the genuine frame's own), an exact replay of a genuine frame 1 to 13 frames old, a bad
    /// CRC and a short frame — what a forger, a gateway with two paths or late frames put on
    /// a bus. A receiver with `max_delta_counter` 2 (the default) rejects all of them, and
    /// must use exactly the genuine frames it would have used without them.
    Inject,
}

/// A scripted bus fault.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BusFault {
    /// What happens.
    pub kind: BusFaultKind,
    /// DBC message name; required for every kind but `silent`.
    #[serde(default)]
    pub message: Option<String>,
    /// From this time, s.
    pub start_s: f64,
    /// Until this time, s (`None`: to the end).
    #[serde(default)]
    pub end_s: Option<f64>,
    /// For `delay`: how late, s.
    #[serde(default)]
    pub delay_s: Option<f64>,
}

/// The controller section of a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerRef {
    /// Suspension law (`"passive"`, or a law the caller of [`run`] provides).
    #[serde(default = "passive_name")]
    pub suspension: String,
    /// Controller configuration file, relative to the scenario file.
    #[serde(default)]
    pub config: Option<PathBuf>,
}

fn passive_name() -> String {
    "passive".into()
}

impl Default for ControllerRef {
    fn default() -> Self {
        Self {
            suspension: passive_name(),
            config: None,
        }
    }
}

/// A scenario file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name shown in reports.
    pub name: String,
    /// Vehicle file, relative to the scenario file.
    pub vehicle: PathBuf,
    /// Road file, relative to the scenario file.
    pub road: PathBuf,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Control loop rate, Hz.
    #[serde(default = "default_rate")]
    pub loop_rate_hz: f64,
    /// Seed of the random road and the sensor noise.
    #[serde(default)]
    pub seed: u64,
    /// Surface under all four wheels.
    #[serde(default)]
    pub surface: SurfaceName,
    /// Optional braking event (vehicles with longitudinal dynamics).
    #[serde(default)]
    pub braking: Option<BrakingEvent>,
    /// For the air-suspension car: `true` runs seed 000's conventional passive suspension.
    #[serde(default)]
    pub conventional_springs: bool,
    /// Controller.
    #[serde(default)]
    pub controller: ControllerRef,
    /// Sensor imperfections and faults.
    #[serde(default)]
    pub sensors: SensorConfig,
    /// Bus faults (virtual ECU only).
    #[serde(default)]
    pub bus_faults: Vec<BusFault>,
}

fn default_rate() -> f64 {
    500.0
}

/// A scenario with its files loaded and checked.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The file as written.
    pub file: ScenarioFile,
    /// Where it was read from.
    pub path: PathBuf,
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// The road.
    pub road: RoadConfig,
}

/// Why a scenario cannot be loaded or run. Names the file and key.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// File unreadable.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// TOML syntax, unknown key or wrong type.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        source: toml::de::Error,
    },
    /// A value out of range.
    #[error("{path}: {key} {requirement}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// What it must be.
        requirement: &'static str,
    },
    /// The vehicle file.
    #[error("vehicle {path}: {source}")]
    Vehicle {
        /// The file.
        path: PathBuf,
        /// Why.
        source: LoadError,
    },
    /// The vehicle parameters for the model.
    #[error("vehicle: {0}")]
    Model(#[from] ParamError),
    /// The road file.
    #[error("road {path}: {source}")]
    Road {
        /// The file.
        path: PathBuf,
        /// Why.
        source: RoadError,
    },
    /// The sensor section.
    #[error("{0}")]
    Sensors(#[from] SensorConfigError),
    /// Metrics could not be computed (e.g. a braking run that never stopped).
    #[error("metrics: {0}")]
    Metrics(#[from] MetricsError),
    /// The controller named is not available to this runner.
    #[error(
        "controller.suspension = {0:?}: not available here (the in-process runner of the plant crate knows \"passive\"; other laws are provided by the caller)"
    )]
    UnknownController(String),
}

impl Scenario {
    /// Reads a scenario file and the vehicle and road files it names.
    ///
    /// # Errors
    /// A missing or malformed file, or a value out of range, named with its key.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&path).map_err(|source| ScenarioError::Io {
            path: path.clone(),
            source,
        })?;
        let file: ScenarioFile = toml::from_str(&text).map_err(|source| ScenarioError::Parse {
            path: path.clone(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let invalid = |key, requirement| ScenarioError::Invalid {
            path: path.clone(),
            key,
            requirement,
        };
        if !(file.duration_s.is_finite() && file.duration_s > 0.0 && file.duration_s <= 3600.0) {
            return Err(invalid("duration_s", "must be in (0, 3600] s"));
        }
        if !(100.0..=1000.0).contains(&file.loop_rate_hz) {
            return Err(invalid("loop_rate_hz", "must be in 100..=1000 Hz"));
        }
        if let Some(b) = &file.braking {
            if !(b.start_s.is_finite() && b.start_s >= 0.0) {
                return Err(invalid("braking.start_s", "must be >= 0"));
            }
            if !(0.0..=25_000.0).contains(&b.driver_pressure_kpa) {
                return Err(invalid(
                    "braking.driver_pressure_kpa",
                    "must be in 0..=25000 kPa",
                ));
            }
            if !(0.0..=5.0).contains(&b.ramp_s) {
                return Err(invalid("braking.ramp_s", "must be in 0..=5 s"));
            }
            if !(0.0..=80.0).contains(&b.initial_speed_mps) {
                return Err(invalid(
                    "braking.initial_speed_mps",
                    "must be in 0..=80 m/s",
                ));
            }
        }
        for f in &file.bus_faults {
            let known = f
                .message
                .as_deref()
                .is_some_and(|m| chassis_can::messages::by_name(m).is_some());
            if f.kind != BusFaultKind::Silent && !known {
                return Err(invalid(
                    "bus_faults.message",
                    "must name a message of chassis.dbc (required except for kind = \"silent\")",
                ));
            }
            if !(f.start_s.is_finite() && f.start_s >= 0.0)
                || f.end_s.is_some_and(|e| e.is_nan() || e <= f.start_s)
            {
                return Err(invalid(
                    "bus_faults.start_s/end_s",
                    "need 0 <= start_s < end_s",
                ));
            }
            if f.kind == BusFaultKind::Delay && !f.delay_s.is_some_and(|d| d > 0.0 && d <= 1.0) {
                return Err(invalid(
                    "bus_faults.delay_s",
                    "kind = \"delay\" needs delay_s in (0, 1] s",
                ));
            }
        }
        file.sensors.validate()?;
        let vehicle_path = base.join(&file.vehicle);
        let vehicle = load_vehicle(&vehicle_path).map_err(|source| ScenarioError::Vehicle {
            path: vehicle_path,
            source,
        })?;
        if file.braking.is_some() && !matches!(vehicle, VehicleParams::FullAirBraking(_)) {
            return Err(invalid(
                "braking",
                "needs a vehicle with longitudinal dynamics (model = \"full_air_braking\")",
            ));
        }
        let road_path = base.join(&file.road);
        let road = RoadConfig::load(&road_path).map_err(|source| ScenarioError::Road {
            path: road_path,
            source,
        })?;
        Ok(Self {
            file,
            path,
            vehicle,
            road,
        })
    }

    /// Distance from front to rear axle, m (1 m for quarter cars, which have no rear wheel).
    #[must_use]
    pub fn wheelbase_m(&self) -> f64 {
        match &self.vehicle {
            VehicleParams::HalfNonlinear(p) => p.body.cg_to_front_m + p.body.cg_to_rear_m,
            VehicleParams::FullNonlinear(p) => p.body.cg_to_front_m + p.body.cg_to_rear_m,
            VehicleParams::FullAirBraking(p) => p.body.cg_to_front_m + p.body.cg_to_rear_m,
            _ => 1.0,
        }
    }

    /// Peak μ of the scenario's surface, when the vehicle has a tire model.
    #[must_use]
    pub fn peak_mu(&self) -> Option<f64> {
        match &self.vehicle {
            VehicleParams::FullAirBraking(p) => {
                Some(p.surfaces.as_array()[self.file.surface.surface().index()].peak_mu)
            }
            _ => None,
        }
    }

    /// Suspension-travel and actuator-force limits of the vehicle, when it has them.
    #[must_use]
    pub fn limits(&self) -> Option<(f64, f64)> {
        match &self.vehicle {
            VehicleParams::QuarterNonlinear(p) => {
                Some((p.limits.suspension_travel_m, p.limits.actuator_force_n))
            }
            VehicleParams::HalfNonlinear(p) => {
                Some((p.limits.suspension_travel_m, p.limits.actuator_force_n))
            }
            VehicleParams::FullNonlinear(p) => {
                Some((p.limits.suspension_travel_m, p.limits.actuator_force_n))
            }
            _ => None,
        }
    }
}

/// The latest sensor frames, as a controller over the bus would have them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorFrames {
    /// Latest frame of each sensor message ([`SENSOR_MESSAGES`] order).
    pub latest: [Option<AnyMessage>; 7],
    /// True for the messages that brought a new frame this tick.
    pub fresh: [bool; 7],
}

/// Actuator commands of one tick, in the units of the command messages.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Commands {
    /// Actuator force per corner, N.
    pub force_n: [f64; 4],
    /// Air-valve command per corner, −1..1.
    pub valve: [f64; 4],
    /// ABS pressure target per wheel, kPa.
    pub abs_pressure_kpa: [f64; 4],
    /// ABS modulating flag per wheel.
    pub abs_modulating: [bool; 4],
}

impl Commands {
    /// The commands as the actuator ECU receives them: clamped to the DBC ranges and quantised
    /// through ACTUATOR_FORCE_CMD, AIR_VALVE_CMD and ABS_CMD.
    #[must_use]
    pub fn quantised(&self) -> Self {
        fn q<M: chassis_can::Message>(values: &[f64], out: &mut [f64]) {
            let mut v = [0.0; 8];
            for ((x, &i), src) in v.iter_mut().zip(M::FIELDS).zip(values) {
                let s = &M::DEF.signals[i];
                *x = src.clamp(s.min, s.max);
            }
            let n = M::FIELDS.len();
            if let Ok(m) = M::from_values(&v[..n])
                && let Ok(p) = m.encode()
                && let Ok(back) = M::decode(p.as_slice())
            {
                back.values(out);
            }
        }
        let mut out = *self;
        let mut f = [0.0; 8];
        q::<ActuatorForceCmd>(&self.force_n, &mut f);
        out.force_n.copy_from_slice(&f[..4]);
        let mut v = [0.0; 8];
        q::<AirValveCmd>(&self.valve, &mut v);
        out.valve.copy_from_slice(&v[..4]);
        let mut a = [0.0; 8];
        let mut src = [0.0; 8];
        src[..4].copy_from_slice(&self.abs_pressure_kpa);
        for k in 0..4 {
            src[4 + k] = f64::from(u8::from(self.abs_modulating[k]));
        }
        q::<AbsCmd>(&src, &mut a);
        out.abs_pressure_kpa.copy_from_slice(&a[..4]);
        for k in 0..4 {
            out.abs_modulating[k] = a[4 + k] > 0.5;
        }
        out
    }
}

/// A control law driven by the runner once per loop tick.
pub trait ControlLaw {
    /// Name shown in logs and reports.
    fn name(&self) -> &str;
    /// True when the plant should use its physically passive variant (no actuator at all).
    fn is_passive(&self) -> bool {
        false
    }
    /// Commands for this tick from the latest sensor frames.
    fn step(&mut self, t_s: f64, frames: &SensorFrames, dt_s: f64) -> Commands;
}

/// The passive baseline: no actuator, valves closed, driver braking directly.
#[derive(Debug, Clone, Copy, Default)]
pub struct Passive;

impl ControlLaw for Passive {
    fn name(&self) -> &str {
        "passive"
    }
    fn is_passive(&self) -> bool {
        true
    }
    fn step(&mut self, _t: f64, _frames: &SensorFrames, _dt: f64) -> Commands {
        Commands::default()
    }
}

// One variant per model; the 37-state air car dominates the size, which is fine for the one
// instance a run holds.
#[allow(clippy::large_enum_variant)]
enum Sim {
    Quarter(Stepper<QuarterCar, 4>),
    QuarterNl(Stepper<NonlinearQuarterCar, 4>),
    Hydraulic(Stepper<HydraulicQuarterCar, 6>),
    Half(Stepper<HalfCar, 8>),
    Full(Stepper<FullCar, 14>),
    Air(Stepper<AirBrakingCar, 37>),
}

macro_rules! each {
    ($sim:expr, $s:ident => $body:expr) => {
        match $sim {
            Sim::Quarter($s) => $body,
            Sim::QuarterNl($s) => $body,
            Sim::Hydraulic($s) => $body,
            Sim::Half($s) => $body,
            Sim::Full($s) => $body,
            Sim::Air($s) => $body,
        }
    };
}

fn stepper<M: Model<N>, const N: usize>(
    model: M,
    max_step: f64,
    x0: Option<SVector<f64, N>>,
) -> Stepper<M, N> {
    let x = x0.unwrap_or_else(|| model.rest_state());
    Stepper::new(model, x, max_step)
}

impl Sim {
    fn new(s: &Scenario, passive: bool) -> Result<Self, ScenarioError> {
        let dt = 1.0 / s.file.loop_rate_hz;
        let step = DEFAULT_MAX_STEP_S.min(dt);
        Ok(match &s.vehicle {
            VehicleParams::QuarterLinear(p) => {
                let m = QuarterCar::new(p)?;
                Self::Quarter(stepper(if passive { m.passive() } else { m }, step, None))
            }
            VehicleParams::QuarterNonlinear(p) => {
                let m = NonlinearQuarterCar::new(p)?;
                Self::QuarterNl(stepper(if passive { m.passive() } else { m }, step, None))
            }
            VehicleParams::QuarterHydraulic(p) => {
                let m = HydraulicQuarterCar::new(p)?;
                let h = m.internal_step_s().min(step);
                Self::Hydraulic(stepper(if passive { m.passive() } else { m }, h, None))
            }
            VehicleParams::HalfNonlinear(p) => {
                let m = HalfCar::new(p)?;
                Self::Half(stepper(if passive { m.passive() } else { m }, step, None))
            }
            VehicleParams::FullNonlinear(p) => {
                let m = FullCar::new(p)?;
                Self::Full(stepper(if passive { m.passive() } else { m }, step, None))
            }
            VehicleParams::FullAirBraking(p) => {
                let kind = if s.file.conventional_springs {
                    SpringKind::Conventional
                } else {
                    SpringKind::Air
                };
                let m = AirBrakingCar::new(p, kind)?;
                let m = if passive { m.passive() } else { m };
                let v0 = s
                    .file
                    .braking
                    .map_or(s.road.speed.mps(), |b| b.initial_speed_mps);
                let x0 = m.rolling_state(v0);
                let h = m.internal_step_s().min(step);
                Self::Air(stepper(m, h, Some(x0)))
            }
        })
    }

    fn has_longitudinal(&self) -> bool {
        matches!(self, Self::Air(_))
    }

    fn outputs(&self, input: &Input) -> Outputs {
        each!(self, s => s.model().outputs(s.time(), s.state(), input))
    }

    fn advance(&mut self, input: &Input, dt: f64, road: &Road) {
        if self.has_longitudinal() {
            // The road under the wheels follows the distance travelled, held over the tick.
            each!(self, s => s.advance(input, dt));
        } else {
            each!(self, s => s.advance_with(input, dt, |t, inp| {
                for (k, r) in road.all(t).iter().enumerate() {
                    inp.road_m[k] = r.z_m;
                    inp.road_rate_mps[k] = r.zdot_mps;
                }
            }));
        }
    }
}

/// Column names of the tick log, in order. Per-corner columns repeat for fl, fr, rl, rr.
pub const LOG_COLUMNS: [&str; 8] = [
    "t_s",
    "heave_m",
    "heave_accel_mps2",
    "pitch_rate_radps",
    "roll_rate_radps",
    "long_accel_mps2",
    "vehicle_speed_mps",
    "distance_m",
];

/// Per-corner columns of the tick log.
pub const LOG_CORNER_COLUMNS: [&str; 9] = [
    "deflection_m",
    "deflection_rate_mps",
    "tire_deflection_m",
    "tire_force_n",
    "actuator_force_n",
    "wheel_speed_radps",
    "slip",
    "brake_pressure_kpa",
    "road_m",
];

/// The tick log: one row per loop tick, of true states.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickLog {
    /// Rows of `LOG_COLUMNS` then `LOG_CORNER_COLUMNS` × 4 corners.
    pub rows: Vec<Vec<f64>>,
    /// Static tire load per corner, N.
    pub static_tire_force_n: [f64; 4],
    /// Corners the model represents.
    pub corner_used: [bool; 4],
}

impl TickLog {
    /// Header line of the CSV.
    #[must_use]
    pub fn header() -> String {
        let mut cols: Vec<String> = LOG_COLUMNS.iter().map(|s| (*s).to_string()).collect();
        for c in ["fl", "fr", "rl", "rr"] {
            for n in LOG_CORNER_COLUMNS {
                cols.push(format!("{n}_{c}"));
            }
        }
        cols.join(",")
    }

    /// The whole log as CSV.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = Self::header();
        s.push('\n');
        for r in &self.rows {
            let line: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
            s.push_str(&line.join(","));
            s.push('\n');
        }
        s
    }

    /// A column by index.
    #[must_use]
    pub fn column(&self, i: usize) -> Vec<f64> {
        self.rows.iter().map(|r| r[i]).collect()
    }

    /// A per-corner column.
    #[must_use]
    pub fn corner_column(&self, name: &str, corner: usize) -> Vec<f64> {
        let j = LOG_CORNER_COLUMNS
            .iter()
            .position(|c| *c == name)
            .expect("known corner column");
        self.column(LOG_COLUMNS.len() + corner * LOG_CORNER_COLUMNS.len() + j)
    }
}

/// Per-corner metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CornerMetrics {
    /// Peak |suspension travel|, m.
    pub travel_peak_m: f64,
    /// RMS suspension travel, m.
    pub travel_rms_m: f64,
    /// Peak |tire deflection|, m.
    pub tire_deflection_peak_m: f64,
    /// RMS tire deflection, m.
    pub tire_deflection_rms_m: f64,
    /// Max |dynamic tire load| / static load.
    pub tire_load_ratio: f64,
    /// Peak |actuator force|, N.
    pub force_peak_n: f64,
    /// RMS actuator force, N.
    pub force_rms_n: f64,
    /// Mean |force × deflection rate|, W.
    pub mean_power_w: f64,
}

/// Ride figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RideMetrics {
    /// Peak |heave acceleration|, m/s².
    pub peak_accel_mps2: f64,
    /// RMS heave acceleration, m/s².
    pub rms_accel_mps2: f64,
    /// ISO 2631-1 Wk-weighted RMS, m/s².
    pub weighted_rms_mps2: f64,
    /// Wk-weighted VDV, m/s^1.75.
    pub vdv_mps175: f64,
    /// Crest factor of the weighted acceleration.
    pub crest_factor: f64,
    /// Comfort band of the weighted RMS.
    pub comfort: String,
    /// Peak |body heave|, m.
    pub peak_heave_m: f64,
}

/// Braking figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BrakingSummary {
    /// Speed at brake onset, m/s.
    pub initial_speed_mps: f64,
    /// Stopping distance from brake onset, m.
    pub stopping_distance_m: f64,
    /// Stopping time from brake onset, s.
    pub stopping_time_s: f64,
    /// Mean deceleration, m/s².
    pub mean_deceleration_mps2: f64,
    /// Surface peak μ.
    pub peak_mu: f64,
    /// v0²/(2·μ·g), m.
    pub distance_floor_m: f64,
    /// floor / distance.
    pub distance_efficiency: f64,
    /// Seed 000's η.
    pub deceleration_efficiency: f64,
    /// Per wheel RMS of slip − 0.2 (None when no sample qualifies).
    pub slip_rms_about_target: Vec<Option<f64>>,
    /// Per wheel time locked, s.
    pub lock_time_s: Vec<f64>,
}

/// Constraint checks (seed 001): travel, force, tire load.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ConstraintCheck {
    /// Travel limit, m.
    pub travel_limit_m: f64,
    /// Force limit, N.
    pub force_limit_n: f64,
    /// Peak travel within the limit at every corner.
    pub travel_ok: bool,
    /// Peak force within the limit at every corner.
    pub force_ok: bool,
    /// Tire-load ratio below 1 at every corner.
    pub tire_load_ok: bool,
}

/// Everything a run reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    /// Scenario name.
    pub scenario: String,
    /// Vehicle name.
    pub vehicle: String,
    /// Controller name.
    pub controller: String,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Loop rate, Hz.
    pub loop_rate_hz: f64,
    /// Ride.
    pub ride: RideMetrics,
    /// Corners the model represents, FL FR RL RR order (absent corners omitted).
    pub corners: Vec<CornerMetrics>,
    /// Braking, when the scenario brakes.
    pub braking: Option<BrakingSummary>,
    /// Constraints, when the vehicle has limits.
    pub constraints: Option<ConstraintCheck>,
    /// Bus faults in the file that only the virtual ECU applies.
    pub bus_faults_not_applied: usize,
}

/// The result of [`run`].
#[derive(Debug, Clone)]
pub struct RunResult {
    /// True-state tick log.
    pub log: TickLog,
    /// Metrics.
    pub metrics: RunMetrics,
}

/// A scenario being simulated one loop tick at a time: what the in-process runner and the
/// virtual ECU share, so both produce the same plant, sensor and command path.
///
/// Per tick: [`Runner::sense`] (road under the wheels, driver demand, sensor frames due now),
/// then [`Runner::apply`] (the commands that act over the coming loop period, quantised as the
/// bus carries them; records the tick), then [`Runner::advance`].
pub struct Runner<'a> {
    scenario: &'a Scenario,
    road: Road,
    sim: Sim,
    sensors: Sensors,
    next_due: [f64; 7],
    input: Input,
    log: TickLog,
    k: usize,
    ticks: usize,
    dt: f64,
}

impl std::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("tick", &self.k)
            .field("ticks", &self.ticks)
            .finish_non_exhaustive()
    }
}

impl<'a> Runner<'a> {
    /// Prepares a run; `passive` selects the plant's physically passive variant.
    ///
    /// # Errors
    /// Model construction or road generation.
    pub fn new(scenario: &'a Scenario, passive: bool) -> Result<Self, ScenarioError> {
        let f = &scenario.file;
        let dt = 1.0 / f.loop_rate_hz;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let ticks = (f.duration_s * f.loop_rate_hz).round() as usize;
        let road = Road::new(&scenario.road, scenario.wheelbase_m(), f.seed).map_err(|source| {
            ScenarioError::Road {
                path: scenario.path.clone(),
                source,
            }
        })?;
        let input = Input {
            surface: [f.surface.surface(); 4],
            cruise_speed_mps: road.speed_mps(),
            ..Input::default()
        };
        Ok(Self {
            scenario,
            sim: Sim::new(scenario, passive)?,
            sensors: Sensors::new(&f.sensors)?,
            road,
            next_due: [0.0; 7],
            input,
            log: TickLog {
                rows: Vec::with_capacity(ticks),
                ..TickLog::default()
            },
            k: 0,
            ticks,
            dt,
        })
    }

    /// Index of the current tick.
    #[must_use]
    pub fn tick(&self) -> usize {
        self.k
    }

    /// Number of ticks in the scenario.
    #[must_use]
    pub fn ticks(&self) -> usize {
        self.ticks
    }

    /// True once every tick has run.
    #[must_use]
    pub fn done(&self) -> bool {
        self.k >= self.ticks
    }

    /// Loop period, s.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Simulated time of the current tick, s.
    #[must_use]
    pub fn time(&self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let t = self.k as f64 * self.dt;
        t
    }

    /// Updates the road and driver inputs for the current tick and samples the sensors whose
    /// cycle is due: `frames.fresh[i]` marks the messages with a new frame in `frames.latest[i]`.
    pub fn sense(&mut self, frames: &mut SensorFrames) {
        let t = self.time();
        let out0 = self.sim.outputs(&self.input);
        for (w, wheel) in [
            Wheel::FrontLeft,
            Wheel::FrontRight,
            Wheel::RearLeft,
            Wheel::RearRight,
        ]
        .into_iter()
        .enumerate()
        {
            let r = if self.sim.has_longitudinal() {
                self.road
                    .at_distance(wheel, out0.distance_m, out0.vehicle_speed_mps)
            } else {
                self.road.at(wheel, t)
            };
            self.input.road_m[w] = r.z_m;
            self.input.road_rate_mps[w] = r.zdot_mps;
        }
        self.input.brake.driver_demand_pa =
            self.scenario.file.braking.map_or(0.0, |b| b.demand_pa(t));
        let out = self.sim.outputs(&self.input);
        for (i, def) in SENSOR_MESSAGES.iter().enumerate() {
            frames.fresh[i] = false;
            if t + 1e-9 >= self.next_due[i] {
                self.next_due[i] += f64::from(def.cycle_time_ms) / 1000.0;
                if let Some(m) = self.sensors.sample(i, t, &out, &self.input) {
                    frames.latest[i] = Some(m);
                    frames.fresh[i] = true;
                }
            }
        }
    }

    /// Sets the commands that act over the coming loop period (quantised through the DBC) and
    /// records the tick's true state.
    pub fn apply(&mut self, commands: &Commands) {
        let cmd = commands.quantised();
        let input = &mut self.input;
        input.force_n = cmd.force_n;
        input.valve = cmd.valve;
        for w in 0..4 {
            input.brake.pressure_cmd_pa[w] = cmd.abs_pressure_kpa[w] * 1000.0;
            input.brake.modulating[w] = cmd.abs_modulating[w];
        }
        let out = self.sim.outputs(&self.input);
        if self.k == 0 {
            self.log.static_tire_force_n = out.static_tire_force_n;
            self.log.corner_used = out.corner_used;
        }
        let mut row = Vec::with_capacity(LOG_COLUMNS.len() + 4 * LOG_CORNER_COLUMNS.len());
        row.extend_from_slice(&[
            self.time(),
            out.heave_m,
            out.heave_accel_mps2,
            out.pitch_rate_radps,
            out.roll_rate_radps,
            out.long_accel_mps2,
            out.vehicle_speed_mps,
            out.distance_m,
        ]);
        for c in 0..4 {
            row.extend_from_slice(&[
                out.deflection_m[c],
                out.deflection_rate_mps[c],
                out.tire_deflection_m[c],
                out.tire_force_n[c],
                out.actuator_force_n[c],
                out.wheel_speed_radps[c],
                out.slip[c],
                out.brake_pressure_pa[c] / 1000.0,
                self.input.road_m[c],
            ]);
        }
        self.log.rows.push(row);
    }

    /// Integrates the plant over one loop period and moves to the next tick.
    pub fn advance(&mut self) {
        self.sim.advance(&self.input, self.dt, &self.road);
        self.k += 1;
    }

    /// The true-state log so far.
    #[must_use]
    pub fn log(&self) -> &TickLog {
        &self.log
    }

    /// Ends the run: the log and its metrics.
    ///
    /// # Errors
    /// Metrics that cannot be computed (e.g. a braking run that never stopped).
    pub fn finish(self, controller: &str) -> Result<RunResult, ScenarioError> {
        let metrics = compute_metrics(
            self.scenario,
            controller,
            &self.log,
            wheel_radius(self.scenario),
        )?;
        Ok(RunResult {
            log: self.log,
            metrics,
        })
    }
}

/// Runs a scenario in-process with a control law.
///
/// # Errors
/// Model construction, road generation, or metrics (e.g. a stop that never completes).
pub fn run(scenario: &Scenario, law: &mut dyn ControlLaw) -> Result<RunResult, ScenarioError> {
    let mut runner = Runner::new(scenario, law.is_passive())?;
    let mut frames = SensorFrames::default();
    while !runner.done() {
        runner.sense(&mut frames);
        let cmd = law.step(runner.time(), &frames, runner.dt());
        runner.apply(&cmd);
        runner.advance();
    }
    runner.finish(law.name())
}

fn wheel_radius(s: &Scenario) -> f64 {
    match &s.vehicle {
        VehicleParams::FullAirBraking(p) => p.wheel.radius_m,
        _ => 0.0,
    }
}

fn compute_metrics(
    scenario: &Scenario,
    controller: &str,
    log: &TickLog,
    wheel_radius_m: f64,
) -> Result<RunMetrics, ScenarioError> {
    let f = &scenario.file;
    let fs = f.loop_rate_hz;
    let accel = log.column(2);
    let rc = metrics::ride_comfort(&accel, fs)?;
    let heave = log.column(1);
    let mut corners = Vec::new();
    for c in 0..4 {
        if !log.corner_used[c] {
            continue;
        }
        let travel = metrics::peak_rms(&log.corner_column("deflection_m", c))?;
        let tire = metrics::peak_rms(&log.corner_column("tire_deflection_m", c))?;
        let stat = log.static_tire_force_n[c];
        let dynamic: Vec<f64> = log
            .corner_column("tire_force_n", c)
            .iter()
            .map(|x| x - stat)
            .collect();
        let ratio = metrics::tire_load_ratio(&dynamic, stat)?;
        let act = metrics::actuator_metrics(
            &log.corner_column("actuator_force_n", c),
            &log.corner_column("deflection_rate_mps", c),
        )?;
        corners.push(CornerMetrics {
            travel_peak_m: travel.peak,
            travel_rms_m: travel.rms,
            tire_deflection_peak_m: tire.peak,
            tire_deflection_rms_m: tire.rms,
            tire_load_ratio: ratio,
            force_peak_n: act.peak_force_n,
            force_rms_n: act.rms_force_n,
            mean_power_w: act.mean_abs_power_w,
        });
    }
    let braking = match (f.braking, scenario.peak_mu()) {
        (Some(b), Some(mu)) => {
            let g = match &scenario.vehicle {
                VehicleParams::FullAirBraking(p) => p.gravity_mps2,
                _ => 9.81,
            };
            // From brake onset on.
            let start = log.rows.iter().position(|r| r[0] >= b.start_s).unwrap_or(0);
            let v: Vec<f64> = log.rows[start..].iter().map(|r| r[6]).collect();
            let wheels: Vec<Vec<f64>> = (0..4)
                .map(|c| {
                    log.corner_column("wheel_speed_radps", c)[start..]
                        .iter()
                        .map(|w| w * wheel_radius_m)
                        .collect()
                })
                .collect();
            let refs: Vec<&[f64]> = wheels.iter().map(Vec::as_slice).collect();
            let spec = BrakingSpec {
                mu,
                g_mps2: g,
                target_slip: 0.2,
                stop_speed_mps: 0.1,
                lock: LockCriterion::default(),
            };
            let m = metrics::braking_metrics(&v, &refs, fs, &spec)?;
            Some(BrakingSummary {
                initial_speed_mps: m.initial_speed_mps,
                stopping_distance_m: m.stopping_distance_m,
                stopping_time_s: m.stopping_time_s,
                mean_deceleration_mps2: m.mean_deceleration_mps2,
                peak_mu: mu,
                distance_floor_m: m.distance_floor_m,
                distance_efficiency: m.distance_efficiency,
                deceleration_efficiency: m.deceleration_efficiency,
                slip_rms_about_target: m.slip_rms_about_target,
                lock_time_s: m.lock_time_s,
            })
        }
        _ => None,
    };
    let constraints = scenario.limits().map(|(travel, force)| ConstraintCheck {
        travel_limit_m: travel,
        force_limit_n: force,
        travel_ok: corners.iter().all(|c| c.travel_peak_m <= travel),
        force_ok: corners.iter().all(|c| c.force_peak_n <= force),
        tire_load_ok: corners.iter().all(|c| c.tire_load_ratio < 1.0),
    });
    Ok(RunMetrics {
        scenario: f.name.clone(),
        vehicle: scenario.vehicle.name().to_string(),
        controller: controller.to_string(),
        duration_s: f.duration_s,
        loop_rate_hz: fs,
        ride: RideMetrics {
            peak_accel_mps2: rc.peak_mps2,
            rms_accel_mps2: rc.rms_mps2,
            weighted_rms_mps2: rc.weighted_rms_mps2,
            vdv_mps175: rc.vdv_mps175,
            crest_factor: rc.crest_factor,
            comfort: rc.comfort.band.label().to_string(),
            peak_heave_m: metrics::peak_abs(&heave)?,
        },
        corners,
        braking,
        constraints,
        bus_faults_not_applied: f.bus_faults.len(),
    })
}

/// The control law a scenario file names, for the laws this crate knows.
///
/// # Errors
/// [`ScenarioError::UnknownController`] for any other name.
pub fn builtin_law(scenario: &Scenario) -> Result<Box<dyn ControlLaw>, ScenarioError> {
    match scenario.file.controller.suspension.as_str() {
        "passive" => Ok(Box::new(Passive)),
        other => Err(ScenarioError::UnknownController(other.to_string())),
    }
}
