//! The daemon's configuration: TOML typed with serde (`deny_unknown_fields`), then validated
//! into an immutable [`Config`] before any socket is opened.
//!
//! Every error names the key and the allowed range ([`ConfigError`]); `chassisd` exits with
//! code 78 (`EX_CONFIG`) on any of them. Paths inside the file (vehicle, controller
//! parameters, telemetry) are relative to the file's directory.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use chassis_can::MessageDef;
use chassis_can::busload::{self, BusLoad};
use chassis_can::busload::{per_tick, ticks_per_cycle};
use chassis_can::e2e::E2eConfig;
use chassis_can::messages;
use controllers::pid::{PidConfig, PidConfigError};
use controllers::skyhook::{SkyhookConfig, SkyhookConfigError};
use serde::Deserialize;

use crate::io::Input;

/// Exit code for a configuration error (`EX_CONFIG` of sysexits.h).
pub const EX_CONFIG: i32 = 78;

/// Allowed loop rates, Hz.
pub const RATE_RANGE_HZ: (u32, u32) = (100, 1000);

/// Classic CAN bitrates the bus-load computation accepts, bit/s.
pub const BITRATE_RANGE: (u32, u32) = (10_000, 1_000_000);

// ------------------------------------------------------------------------------------------
// Raw (serde) shape of the file
// ------------------------------------------------------------------------------------------

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    can: RawCan,
    #[serde(rename = "loop")]
    timing: RawLoop,
    vehicle: RawVehicle,
    suspension: RawSuspension,
    #[serde(default)]
    air_valves: RawValves,
    #[serde(default)]
    abs: RawAbs,
    #[serde(default)]
    supervisor: RawSupervisor,
    limits: RawLimits,
    #[serde(default)]
    timeouts: RawTimeouts,
    #[serde(default)]
    logging: RawLogging,
    #[serde(default)]
    telemetry: RawTelemetry,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCan {
    interface: String,
    bitrate: u32,
    /// Skip the check that the interface exists (for `check-config` on another machine).
    #[serde(default = "yes")]
    check_interface: bool,
    /// The plant messages on this bus (DBC names); default: all of them. Only these count
    /// in the bus load.
    #[serde(default)]
    inputs: Option<Vec<String>>,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLoop {
    rate_hz: u32,
    clock: ClockMode,
    #[serde(default)]
    sync_timeout_ms: Option<f64>,
    #[serde(default)]
    realtime: RawRealtime,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRealtime {
    #[serde(default = "default_priority")]
    priority: u32,
    #[serde(default)]
    cpu: Option<usize>,
    #[serde(default = "yes")]
    lock_memory: bool,
    #[serde(default)]
    cpu_dma_latency: bool,
    #[serde(default = "yes")]
    enabled: bool,
}

impl Default for RawRealtime {
    fn default() -> Self {
        Self {
            priority: default_priority(),
            cpu: None,
            lock_memory: true,
            cpu_dma_latency: false,
            enabled: true,
        }
    }
}

fn default_priority() -> u32 {
    80
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    file: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuspension {
    law: SuspensionLawKind,
    /// Skyhook parameters: a file of the controllers' `SkyhookConfig` (relative path).
    #[serde(default)]
    skyhook_file: Option<PathBuf>,
    /// Skyhook parameters inline, instead of a file.
    #[serde(default)]
    skyhook: Option<SkyhookConfig>,
    /// PID parameters: a file of the controllers' `PidConfig` (relative path).
    #[serde(default)]
    pid_file: Option<PathBuf>,
    /// PID parameters inline, instead of a file.
    #[serde(default)]
    pid: Option<PidConfig>,
    #[serde(default)]
    estimator: RawEstimator,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEstimator {
    #[serde(default = "default_leak_hz")]
    heave_leak_hz: f64,
    #[serde(default = "default_rate_filter_hz")]
    deflection_rate_filter_hz: f64,
}

impl Default for RawEstimator {
    fn default() -> Self {
        Self {
            heave_leak_hz: default_leak_hz(),
            deflection_rate_filter_hz: default_rate_filter_hz(),
        }
    }
}

fn default_leak_hz() -> f64 {
    0.3
}
fn default_rate_filter_hz() -> f64 {
    40.0
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawValves {
    #[serde(default)]
    law: ValveLawKind,
    /// Levelling parameters: a file of the controllers' `LevellingConfig` (relative path).
    #[serde(default)]
    params_file: Option<PathBuf>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAbs {
    #[serde(default)]
    law: AbsLawKind,
    /// ABS parameters: a file of the controllers' `RuleAbsConfig` or `AbsPidConfig`.
    #[serde(default)]
    params_file: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSupervisor {
    #[serde(default = "default_required")]
    required: Vec<String>,
    #[serde(default = "default_arm_ms")]
    arm_ms: f64,
    #[serde(default = "default_hold_ms")]
    safestop_hold_ms: f64,
    #[serde(default)]
    max_degraded_ms: f64,
    #[serde(default = "default_busoff_ms")]
    bus_off_recovery_ms: f64,
}

impl Default for RawSupervisor {
    fn default() -> Self {
        Self {
            required: default_required(),
            arm_ms: default_arm_ms(),
            safestop_hold_ms: default_hold_ms(),
            max_degraded_ms: 0.0,
            bus_off_recovery_ms: default_busoff_ms(),
        }
    }
}

fn default_required() -> Vec<String> {
    ["BODY_IMU", "RIDE_HEIGHT", "WHEEL_SPEED"]
        .map(String::from)
        .to_vec()
}
fn default_arm_ms() -> f64 {
    100.0
}
fn default_hold_ms() -> f64 {
    200.0
}
fn default_busoff_ms() -> f64 {
    200.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    force_max_n: f64,
    force_slew_n_per_ms: f64,
    #[serde(default = "one")]
    valve_max: f64,
    #[serde(default = "default_valve_slew")]
    valve_slew_per_ms: f64,
    #[serde(default = "default_abs_max")]
    abs_pressure_max_kpa: f64,
    #[serde(default = "default_abs_slew")]
    abs_pressure_slew_kpa_per_ms: f64,
    #[serde(default = "default_stale_ms")]
    stale_input_ms: f64,
}

fn one() -> f64 {
    1.0
}
fn default_valve_slew() -> f64 {
    0.05
}
fn default_abs_max() -> f64 {
    20_000.0
}
fn default_abs_slew() -> f64 {
    200.0
}
fn default_stale_ms() -> f64 {
    20.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTimeouts {
    #[serde(default = "default_cycles")]
    cycles: u32,
    #[serde(default)]
    per_message: BTreeMap<String, u32>,
    #[serde(default = "default_max_delta")]
    max_delta_counter: u8,
    #[serde(default = "default_good")]
    good_to_valid: u8,
    /// Removed: kept only to name it in the error (rejected frames no longer invalidate).
    #[serde(default)]
    bad_to_invalid: Option<toml::Value>,
    #[serde(default)]
    max_age_ms: Option<f64>,
}

impl Default for RawTimeouts {
    fn default() -> Self {
        Self {
            cycles: default_cycles(),
            per_message: BTreeMap::new(),
            max_delta_counter: default_max_delta(),
            good_to_valid: default_good(),
            bad_to_invalid: None,
            max_age_ms: None,
        }
    }
}

fn default_cycles() -> u32 {
    3
}
fn default_max_delta() -> u8 {
    2
}
fn default_good() -> u8 {
    3
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLogging {
    #[serde(default = "default_level")]
    level: String,
    #[serde(default)]
    format: LogFormat,
}

impl Default for RawLogging {
    fn default() -> Self {
        Self {
            level: default_level(),
            format: LogFormat::default(),
        }
    }
}

fn default_level() -> String {
    "info".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTelemetry {
    #[serde(default)]
    status_socket: Option<PathBuf>,
    #[serde(default = "default_snapshot_hz")]
    snapshot_hz: f64,
    #[serde(default)]
    record_file: Option<PathBuf>,
    #[serde(default = "default_record_capacity")]
    record_capacity: usize,
}

impl Default for RawTelemetry {
    fn default() -> Self {
        Self {
            status_socket: None,
            snapshot_hz: default_snapshot_hz(),
            record_file: None,
            record_capacity: default_record_capacity(),
        }
    }
}

fn default_snapshot_hz() -> f64 {
    20.0
}
fn default_record_capacity() -> usize {
    8192
}

// ------------------------------------------------------------------------------------------
// Validated configuration
// ------------------------------------------------------------------------------------------

/// Where the loop's ticks come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ClockMode {
    /// Fixed rate on `CLOCK_MONOTONIC` with absolute deadlines (the rig).
    #[serde(rename = "monotonic")]
    Monotonic,
    /// One tick per `PLANT_SYNC` frame from the plant (lockstep HIL).
    #[serde(rename = "can-sync")]
    CanSync,
}

impl ClockMode {
    /// The config spelling.
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::Monotonic => "monotonic",
            Self::CanSync => "can-sync",
        }
    }
}

/// Suspension control law in the loop (when all its inputs are valid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SuspensionLawKind {
    /// Zero actuator force.
    Passive,
    /// Skyhook / groundhook / hybrid from the `controllers` crate.
    Skyhook,
    /// PID per corner on the estimated body velocity, from the `controllers` crate.
    Pid,
}

impl SuspensionLawKind {
    /// The config spelling.
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::Passive => "passive",
            Self::Skyhook => "skyhook",
            Self::Pid => "pid",
        }
    }
}

/// Air-spring valve law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ValveLawKind {
    /// Valves closed (no levelling).
    #[default]
    Closed,
    /// Ride-height levelling from the `controllers` crate (needs `params_file`).
    Levelling,
}

impl ValveLawKind {
    /// The config spelling.
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::Closed => "closed",
            Self::Levelling => "levelling",
        }
    }
}

/// ABS law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AbsLawKind {
    /// Driver pressure passes through; the modulator is never active.
    #[default]
    PassThrough,
    /// The rule-based (phase/threshold) ABS of the `controllers` crate.
    RuleBased,
    /// PID slip control of the `controllers` crate (seed 000).
    PidSlip,
}

impl AbsLawKind {
    /// The config spelling.
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Self::PassThrough => "pass-through",
            Self::RuleBased => "rule-based",
            Self::PidSlip => "pid-slip",
        }
    }
}

/// ABS law and its validated parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbsConfig {
    /// Configured law.
    pub law: AbsLawKind,
    /// `rule-based` parameters.
    pub rule: Option<controllers::abs::RuleAbsConfig>,
    /// `pid-slip` parameters.
    pub pid: Option<controllers::abs::AbsPidConfig>,
}

/// Air-valve law and its validated parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveConfig {
    /// Configured law.
    pub law: ValveLawKind,
    /// `levelling` parameters.
    pub levelling: Option<controllers::abs::LevellingConfig>,
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogFormat {
    /// Human-readable lines (no colours and no timestamps under journald).
    #[default]
    Text,
    /// One JSON object per line.
    Json,
}

/// CAN interface.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CanConfig {
    /// Interface name (`can0`, `vcan0`).
    pub interface: String,
    /// Bus bitrate, bit/s (for the bus-load budget; the interface's own bitrate is set by
    /// the link bring-up, see `systemd/`).
    pub bitrate: u32,
    /// The plant messages on this bus (all of the DBC's unless `can.inputs` narrows them).
    pub inputs: InputSet,
}

/// Real-time settings of the loop thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeConfig {
    /// Try `SCHED_FIFO` and friends at all.
    pub enabled: bool,
    /// `SCHED_FIFO` priority 1..=99.
    pub priority: u8,
    /// Pin the loop thread to this CPU.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
    /// Hold `/dev/cpu_dma_latency` at 0 µs (no deep CPU idle states) while running.
    pub cpu_dma_latency: bool,
}

/// The loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopConfig {
    /// Ticks per second.
    pub rate_hz: u32,
    /// Nominal period, ns.
    pub period_ns: u64,
    /// Tick source.
    pub clock: ClockMode,
    /// `can-sync`: no SYNC for this long is "sync lost" (ns).
    pub sync_timeout_ns: u64,
    /// Real-time thread settings.
    pub realtime: RealtimeConfig,
}

/// Vehicle geometry the estimator needs (from the vehicle file, through the plant's loader).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleGeometry {
    /// The file's `name`.
    pub name: String,
    /// The file's `model`.
    pub model: &'static str,
    /// CG to front axle, m (0 for a quarter car).
    pub cg_to_front_m: f64,
    /// CG to rear axle, m.
    pub cg_to_rear_m: f64,
    /// CG to each side's suspension, m (0 without roll).
    pub roll_arm_m: f64,
    /// Wheel rolling radius, m, when the vehicle file has one (braking models).
    pub wheel_radius_m: Option<f64>,
}

/// Body/wheel velocity estimator (see [`crate::estimator`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Corner frequency of the leaky integrator of heave acceleration, Hz.
    pub heave_leak_hz: f64,
    /// Low-pass corner of the ride-height differentiator, Hz.
    pub deflection_rate_filter_hz: f64,
}

/// Suspension controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuspensionConfig {
    /// Configured law.
    pub law: SuspensionLawKind,
    /// Skyhook parameters (validated by the controllers crate) when `law = "skyhook"`.
    pub skyhook: Option<SkyhookConfig>,
    /// PID parameters (validated by the controllers crate) when `law = "pid"`; the output
    /// limits never wider than the safety gate's force bound.
    pub pid: Option<PidConfig>,
    /// Estimator.
    pub estimator: EstimatorConfig,
}

/// Supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SupervisorConfig {
    /// Inputs that must all be valid for Active.
    pub required: InputSet,
    /// Required inputs valid for this long before Standby/Degraded → Active (ns).
    pub arm_ns: u64,
    /// Least time in SafeStop after its cause cleared (ns).
    pub safestop_hold_ns: u64,
    /// Degraded longer than this → SafeStop (ns; `None`: no limit).
    pub max_degraded_ns: Option<u64>,
    /// Bus-off is taken as recovered after this long with traffic flowing again (ns).
    pub bus_off_recovery_ns: u64,
}

/// Safety-gate limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// |force| bound, N (≤ the DBC's 8000).
    pub force_max_n: f64,
    /// Force slew limit, N per second.
    pub force_slew_n_per_s: f64,
    /// |valve| bound (≤ 1).
    pub valve_max: f64,
    /// Valve slew limit, per second.
    pub valve_slew_per_s: f64,
    /// ABS pressure bound, kPa (≤ 20000).
    pub abs_pressure_max_kpa: f64,
    /// ABS pressure slew limit, kPa per second.
    pub abs_pressure_slew_kpa_per_s: f64,
    /// A command computed from inputs older than this is suppressed (ns).
    pub stale_input_ns: u64,
}

/// A set of inputs as a bit mask over [`Input`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InputSet(pub u16);

impl InputSet {
    /// Adds an input.
    #[must_use]
    pub const fn with(self, i: Input) -> Self {
        Self(self.0 | 1 << i as u16)
    }
    /// True when the set holds `i`.
    #[must_use]
    pub const fn contains(self, i: Input) -> bool {
        self.0 & (1 << i as u16) != 0
    }
    /// The inputs in the set.
    pub fn iter(self) -> impl Iterator<Item = Input> {
        Input::ALL.into_iter().filter(move |i| self.contains(*i))
    }
}

/// Telemetry.
#[derive(Debug, Clone, PartialEq)]
pub struct TelemetryConfig {
    /// Unix socket of the status endpoint (none: no endpoint).
    pub status_socket: Option<PathBuf>,
    /// Status snapshots per second from the loop.
    pub snapshot_hz: f64,
    /// Tick recording file (CSV), if any.
    pub record_file: Option<PathBuf>,
    /// Ring capacity between the loop and the recorder, ticks.
    pub record_capacity: usize,
}

/// Logging.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoggingConfig {
    /// `tracing` filter directive (`info`, `chassisd=debug`, ...).
    pub level: String,
    /// Output format.
    pub format: LogFormat,
}

/// The validated, immutable configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The file it came from.
    pub source: PathBuf,
    /// CAN interface.
    pub can: CanConfig,
    /// The loop.
    pub timing: LoopConfig,
    /// Vehicle geometry.
    pub vehicle: VehicleGeometry,
    /// Suspension.
    pub suspension: SuspensionConfig,
    /// Air valves.
    pub air_valves: ValveConfig,
    /// ABS.
    pub abs: AbsConfig,
    /// Supervisor.
    pub supervisor: SupervisorConfig,
    /// Safety gate.
    pub limits: Limits,
    /// E2E receiver tuning per input, in [`Input::ALL`] order.
    pub e2e: [E2eConfig; Input::COUNT],
    /// Logging.
    pub logging: LoggingConfig,
    /// Telemetry.
    pub telemetry: TelemetryConfig,
}

// ------------------------------------------------------------------------------------------
// Errors
// ------------------------------------------------------------------------------------------

/// A value outside its allowed range. Small and `Copy`; names the key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Invalid {
    /// Dotted key, e.g. `loop.rate_hz`.
    pub key: &'static str,
    /// Sub-key for keyed tables (a message name), if any.
    pub sub: Option<&'static str>,
    /// The value found.
    pub value: f64,
    /// What is allowed, e.g. `100..=1000`.
    pub allowed: &'static str,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.sub {
            Some(s) => write!(f, "{}.{s}", self.key)?,
            None => write!(f, "{}", self.key)?,
        }
        write!(
            f,
            " = {} is out of range (allowed: {})",
            self.value, self.allowed
        )
    }
}

/// Any configuration problem. Displayed on one line.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax, unknown key, wrong type, missing key.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// File.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message (one line).
        message: String,
    },
    /// A value out of range.
    #[error("{path}: {invalid}")]
    Invalid {
        /// File.
        path: String,
        /// What.
        invalid: Invalid,
    },
    /// A key with a value that is not one of the allowed names.
    #[error("{path}: {key} = {value:?} is not allowed (allowed: {allowed})")]
    Name {
        /// File.
        path: String,
        /// Key.
        key: &'static str,
        /// Value found.
        value: String,
        /// Allowed values.
        allowed: String,
    },
    /// The interface does not exist or is not CAN.
    #[error(
        "{path}: can.interface = {name:?}: {problem} (allowed: an existing CAN or vcan interface)"
    )]
    Interface {
        /// File.
        path: String,
        /// Interface name.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// A rule between keys.
    #[error("{path}: {key}: {problem}")]
    Rule {
        /// File.
        path: String,
        /// Key.
        key: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// The vehicle file.
    #[error("{path}: vehicle.file = {file:?}: {message}")]
    Vehicle {
        /// File.
        path: String,
        /// The vehicle file.
        file: String,
        /// The plant loader's message.
        message: String,
    },
    /// A controller's own validation.
    #[error("{path}: suspension: {source}")]
    Skyhook {
        /// File.
        path: String,
        /// The controllers crate's error (names the parameter).
        source: SkyhookConfigError,
    },
    /// The PID law's own validation (the message names `pid.<parameter>`).
    #[error("{path}: suspension.{source}")]
    Pid {
        /// File.
        path: String,
        /// The controllers crate's error (names the parameter).
        source: PidConfigError,
    },
    /// The message set does not fit the bus.
    #[error(
        "{path}: loop.rate_hz = {rate_hz} needs {load_pct:.1} % of can.bitrate = {bitrate} bit/s \
         (worst case), over the {budget_pct:.0} % budget"
    )]
    BusLoad {
        /// File.
        path: String,
        /// Loop rate.
        rate_hz: u32,
        /// Bitrate.
        bitrate: u32,
        /// Worst-case load, %.
        load_pct: f64,
        /// Budget, %.
        budget_pct: f64,
    },
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn parse_error(path: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    let (line, column) = e.span().map_or((1, 1), |span| {
        let before = &text[..span.start.min(text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        (line, column)
    });
    ConfigError::Parse {
        path: path.to_string(),
        line,
        column,
        message: one_line(e.message()),
    }
}

// ------------------------------------------------------------------------------------------
// Loading and validation
// ------------------------------------------------------------------------------------------

impl Config {
    /// Reads, parses and validates a configuration file. Opens no socket.
    ///
    /// # Errors
    /// The first problem found, naming the key and what is allowed.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: shown.clone(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates configuration text; `source` names it and anchors relative paths.
    ///
    /// # Errors
    /// The first problem found.
    pub fn from_toml(text: &str, source: &Path) -> Result<Self, ConfigError> {
        let shown = source.display().to_string();
        let raw: RawConfig = toml::from_str(text).map_err(|e| parse_error(&shown, text, &e))?;
        let dir = source.parent().map_or_else(PathBuf::new, Path::to_path_buf);
        validate(raw, source, &shown, &dir)
    }

    /// The bus load of the configured message set (per-tick messages at the loop rate).
    #[must_use]
    pub fn bus_load(&self) -> BusLoad {
        bus_load_with(self.timing.rate_hz, self.can.bitrate, self.can.inputs)
    }

    /// How many ticks between two frames of an output message.
    #[must_use]
    pub fn tx_every(&self, def: &MessageDef) -> u32 {
        ticks_per_cycle(def, f64::from(self.timing.rate_hz))
    }
}

/// Every plant message of the DBC (the default `can.inputs`).
#[must_use]
pub fn all_inputs() -> InputSet {
    Input::ALL
        .into_iter()
        .fold(InputSet::default(), InputSet::with)
}

/// Bus load of the whole DBC set with the per-tick messages at `rate_hz` and our slower
/// outputs on whole ticks.
#[must_use]
pub fn bus_load_at(rate_hz: u32, bitrate: u32) -> BusLoad {
    bus_load_with(rate_hz, bitrate, all_inputs())
}

/// [`bus_load_at`] for a bus that carries only the plant messages in `inputs` (our outputs
/// are always counted: the loop sends all of them).
#[must_use]
pub fn bus_load_with(rate_hz: u32, bitrate: u32, inputs: InputSet) -> BusLoad {
    let period_ms = 1000.0 / f64::from(rate_hz);
    let on_bus: Vec<&'static MessageDef> = messages::ALL
        .iter()
        .copied()
        .filter(|d| Input::by_id(u32::from(d.id)).is_none_or(|i| inputs.contains(i)))
        .collect();
    busload::bus_load(&on_bus, bitrate, |def| {
        if per_tick(def) {
            Some(period_ms)
        } else if def.sender == "CHASSISD" {
            Some(f64::from(ticks_per_cycle(def, f64::from(rate_hz))) * period_ms)
        } else {
            None
        }
    })
}

fn ms_to_ns(ms: f64) -> u64 {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let ns = (ms * 1e6).round() as u64;
    ns
}

#[allow(clippy::too_many_lines)]
fn validate(raw: RawConfig, source: &Path, shown: &str, dir: &Path) -> Result<Config, ConfigError> {
    let invalid = |key: &'static str, value: f64, allowed: &'static str| ConfigError::Invalid {
        path: shown.to_string(),
        invalid: Invalid {
            key,
            sub: None,
            value,
            allowed,
        },
    };
    let rule = |key: &'static str, problem: String| ConfigError::Rule {
        path: shown.to_string(),
        key,
        problem,
    };
    let ms = |key: &'static str, v: f64, allowed: &'static str, lo: f64, hi: f64| {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(v)
        } else {
            Err(invalid(key, v, allowed))
        }
    };

    // [can]
    let iface = raw.can.interface.trim().to_string();
    if iface.is_empty() || iface.len() >= libc::IF_NAMESIZE || iface.contains('/') {
        return Err(ConfigError::Name {
            path: shown.into(),
            key: "can.interface",
            value: raw.can.interface,
            allowed: "an interface name of 1 to 15 characters".into(),
        });
    }
    if !(BITRATE_RANGE.0..=BITRATE_RANGE.1).contains(&raw.can.bitrate) {
        return Err(invalid(
            "can.bitrate",
            f64::from(raw.can.bitrate),
            "10000..=1000000 bit/s (classic CAN)",
        ));
    }
    if raw.can.check_interface {
        check_interface(&iface).map_err(|problem| ConfigError::Interface {
            path: shown.into(),
            name: iface.clone(),
            problem,
        })?;
    }
    let on_bus = match &raw.can.inputs {
        None => all_inputs(),
        Some(names) => {
            if names.is_empty() {
                return Err(rule(
                    "can.inputs",
                    "empty: omit the key for all of the DBC's plant messages".into(),
                ));
            }
            let mut set = InputSet::default();
            for name in names {
                let input = Input::by_name(name).ok_or_else(|| ConfigError::Name {
                    path: shown.into(),
                    key: "can.inputs",
                    value: name.clone(),
                    allowed: Input::names(),
                })?;
                set = set.with(input);
            }
            set
        }
    };
    // An input the loop needs must be on the bus (checked against what the laws and the
    // supervisor need below), so the bus load counts every frame the daemon relies on.
    let needs = |input: Input, why: &str| {
        if on_bus.contains(input) {
            Ok(())
        } else {
            Err(rule(
                "can.inputs",
                format!("{why} needs {}, which is not listed", input.def().name),
            ))
        }
    };

    // [loop]
    let rate = raw.timing.rate_hz;
    if !(RATE_RANGE_HZ.0..=RATE_RANGE_HZ.1).contains(&rate) {
        return Err(invalid("loop.rate_hz", f64::from(rate), "100..=1000 Hz"));
    }
    let period_ns = 1_000_000_000 / u64::from(rate);
    let period_ms = 1000.0 / f64::from(rate);
    let sync_timeout_ms = match raw.timing.sync_timeout_ms {
        Some(v) => ms(
            "loop.sync_timeout_ms",
            v,
            "at least 2 loop periods, at most 10000 ms",
            2.0 * period_ms,
            10_000.0,
        )?,
        None => 10.0 * period_ms,
    };
    let rt = &raw.timing.realtime;
    if !(1..=99).contains(&rt.priority) {
        return Err(invalid(
            "loop.realtime.priority",
            f64::from(rt.priority),
            "1..=99 (SCHED_FIFO)",
        ));
    }
    if let Some(cpu) = rt.cpu {
        let n = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        if cpu >= n.max(1024) {
            #[allow(clippy::cast_precision_loss)]
            return Err(invalid(
                "loop.realtime.cpu",
                cpu as f64,
                "a CPU index below 1024",
            ));
        }
    }
    #[allow(clippy::cast_possible_truncation)]
    let realtime = RealtimeConfig {
        enabled: rt.enabled,
        priority: rt.priority as u8,
        cpu: rt.cpu,
        lock_memory: rt.lock_memory,
        cpu_dma_latency: rt.cpu_dma_latency,
    };

    // Bus load with this rate on this bitrate.
    if raw.timing.clock == ClockMode::CanSync {
        needs(Input::PlantSync, "clock = \"can-sync\"")?;
    }
    let load = bus_load_with(rate, raw.can.bitrate, on_bus);
    if !load.within_budget() {
        return Err(ConfigError::BusLoad {
            path: shown.into(),
            rate_hz: rate,
            bitrate: raw.can.bitrate,
            load_pct: load.utilisation() * 100.0,
            budget_pct: busload::BUDGET * 100.0,
        });
    }

    // [vehicle]
    let vfile = dir.join(&raw.vehicle.file);
    let vehicle = load_geometry(&vfile).map_err(|message| ConfigError::Vehicle {
        path: shown.into(),
        file: raw.vehicle.file.display().to_string(),
        message,
    })?;

    // [suspension]
    let est = &raw.suspension.estimator;
    let nyquist = f64::from(rate) / 2.0;
    ms(
        "suspension.estimator.heave_leak_hz",
        est.heave_leak_hz,
        "0.01..=10 Hz",
        0.01,
        10.0,
    )?;
    if !(est.deflection_rate_filter_hz.is_finite()
        && est.deflection_rate_filter_hz >= 1.0
        && est.deflection_rate_filter_hz < nyquist)
    {
        return Err(invalid(
            "suspension.estimator.deflection_rate_filter_hz",
            est.deflection_rate_filter_hz,
            "1 Hz up to below half the loop rate",
        ));
    }
    let pid = validate_pid(&raw.suspension, dir).map_err(|e| match e {
        PidProblem::Rule(key, problem) => rule(key, problem),
        PidProblem::Param(source) => ConfigError::Pid {
            path: shown.into(),
            source,
        },
    })?;
    let skyhook = match (
        raw.suspension.law,
        raw.suspension.skyhook,
        &raw.suspension.skyhook_file,
    ) {
        (_, Some(_), Some(_)) => {
            return Err(rule(
                "suspension.skyhook",
                "give either skyhook_file or an inline [suspension.skyhook], not both".into(),
            ));
        }
        (SuspensionLawKind::Skyhook, inline, file) => {
            let cfg = match (inline, file) {
                (Some(c), None) => c,
                (None, Some(f)) => load_skyhook(&dir.join(f)).map_err(|m| {
                    rule("suspension.skyhook_file", format!("{}: {m}", f.display()))
                })?,
                _ => {
                    return Err(rule(
                        "suspension.skyhook_file",
                        "law = \"skyhook\" needs skyhook_file or an inline [suspension.skyhook]"
                            .into(),
                    ));
                }
            };
            controllers::skyhook::Skyhook::new(cfg).map_err(|source| ConfigError::Skyhook {
                path: shown.into(),
                source,
            })?;
            for (axle, c) in [("front", &cfg.front), ("rear", &cfg.rear)] {
                if c.force_limit_n.is_finite() && c.force_limit_n > 8000.0 {
                    return Err(rule(
                        "suspension.skyhook",
                        format!(
                            "{axle}.force_limit_n = {} exceeds the bus range of 8000 N",
                            c.force_limit_n
                        ),
                    ));
                }
            }
            Some(cfg)
        }
        (SuspensionLawKind::Passive | SuspensionLawKind::Pid, None, None) => None,
        (law, _, _) => {
            return Err(rule(
                "suspension.law",
                format!("skyhook parameters given but law = \"{}\"", law.label()),
            ));
        }
    };
    let mut suspension = SuspensionConfig {
        law: raw.suspension.law,
        skyhook,
        pid,
        estimator: EstimatorConfig {
            heave_leak_hz: est.heave_leak_hz,
            deflection_rate_filter_hz: est.deflection_rate_filter_hz,
        },
    };

    // [abs], [air_valves]: the controllers crate validates its own parameters.
    let abs =
        validate_abs(&raw.abs, dir, &vehicle).map_err(|(key, problem)| ConfigError::Rule {
            path: shown.into(),
            key,
            problem,
        })?;
    let air_valves =
        validate_valves(&raw.air_valves, dir).map_err(|(key, problem)| ConfigError::Rule {
            path: shown.into(),
            key,
            problem,
        })?;

    // [supervisor]
    let sup = &raw.supervisor;
    let mut required = InputSet::default();
    if sup.required.is_empty() {
        return Err(rule(
            "supervisor.required",
            "at least one input must be required".into(),
        ));
    }
    for name in &sup.required {
        let input = Input::by_name(name).ok_or_else(|| ConfigError::Name {
            path: shown.into(),
            key: "supervisor.required",
            value: name.clone(),
            allowed: Input::names(),
        })?;
        if input == Input::PlantSync {
            return Err(rule(
                "supervisor.required",
                "PLANT_SYNC is the tick source, not a sensor input".into(),
            ));
        }
        required = required.with(input);
    }
    if suspension.law == SuspensionLawKind::Skyhook
        && !(required.contains(Input::BodyImu) && required.contains(Input::RideHeight))
    {
        return Err(rule(
            "supervisor.required",
            "law = \"skyhook\" needs BODY_IMU and RIDE_HEIGHT among the required inputs".into(),
        ));
    }
    if suspension.law == SuspensionLawKind::Pid && !required.contains(Input::BodyImu) {
        return Err(rule(
            "supervisor.required",
            "law = \"pid\" needs BODY_IMU among the required inputs".into(),
        ));
    }
    for input in required.iter() {
        needs(input, "supervisor.required")?;
    }
    if air_valves.law == ValveLawKind::Levelling {
        needs(Input::RideHeight, "air_valves.law = \"levelling\"")?;
        // Levelling holds while the driver brakes until the car has stood still: it reads the
        // pedal and the reference speed from VEHICLE_REF.
        needs(Input::VehicleRef, "air_valves.law = \"levelling\"")?;
    }
    if abs.law != AbsLawKind::PassThrough {
        let why = format!("abs.law = \"{}\"", abs.law.label());
        needs(Input::WheelSpeed, &why)?;
        needs(Input::VehicleRef, &why)?;
    }
    let arm = ms(
        "supervisor.arm_ms",
        sup.arm_ms,
        "0..=10000 ms",
        0.0,
        10_000.0,
    )?;
    let hold = ms(
        "supervisor.safestop_hold_ms",
        sup.safestop_hold_ms,
        "0..=60000 ms",
        0.0,
        60_000.0,
    )?;
    let degr = ms(
        "supervisor.max_degraded_ms",
        sup.max_degraded_ms,
        "0 (no limit)..=3600000 ms",
        0.0,
        3_600_000.0,
    )?;
    let busoff = ms(
        "supervisor.bus_off_recovery_ms",
        sup.bus_off_recovery_ms,
        "1..=60000 ms",
        1.0,
        60_000.0,
    )?;
    let supervisor = SupervisorConfig {
        required,
        arm_ns: ms_to_ns(arm),
        safestop_hold_ns: ms_to_ns(hold),
        max_degraded_ns: (degr > 0.0).then(|| ms_to_ns(degr)),
        bus_off_recovery_ns: ms_to_ns(busoff),
    };

    // [limits]
    let l = &raw.limits;
    let force_max = ms(
        "limits.force_max_n",
        l.force_max_n,
        "0 < value <= 8000 N (the bus range)",
        0.0,
        8000.0,
    )?;
    if force_max <= 0.0 {
        return Err(invalid(
            "limits.force_max_n",
            force_max,
            "0 < value <= 8000 N (the bus range)",
        ));
    }
    let pos = |key: &'static str, v: f64, allowed: &'static str| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(invalid(key, v, allowed))
        }
    };
    let force_slew = pos(
        "limits.force_slew_n_per_ms",
        l.force_slew_n_per_ms,
        "> 0 N/ms",
    )?;
    let valve_max = ms("limits.valve_max", l.valve_max, "0..=1", 0.0, 1.0)?;
    let valve_slew = pos(
        "limits.valve_slew_per_ms",
        l.valve_slew_per_ms,
        "> 0 per ms",
    )?;
    let abs_max = ms(
        "limits.abs_pressure_max_kpa",
        l.abs_pressure_max_kpa,
        "0..=20000 kPa",
        0.0,
        20_000.0,
    )?;
    let abs_slew = pos(
        "limits.abs_pressure_slew_kpa_per_ms",
        l.abs_pressure_slew_kpa_per_ms,
        "> 0 kPa/ms",
    )?;
    let stale = ms(
        "limits.stale_input_ms",
        l.stale_input_ms,
        "at least one loop period, at most 1000 ms",
        period_ms,
        1000.0,
    )?;
    if let Some(p) = &mut suspension.pid {
        // The PID's own limits never wider than the gate's, so its anti-windup sees the
        // saturation that really happens.
        p.output_min = p.output_min.max(-force_max);
        p.output_max = p.output_max.min(force_max);
        controllers::pid::Pid::new(*p).map_err(|source| ConfigError::Pid {
            path: shown.into(),
            source,
        })?;
    }
    let limits = Limits {
        force_max_n: force_max,
        force_slew_n_per_s: force_slew * 1000.0,
        valve_max,
        valve_slew_per_s: valve_slew * 1000.0,
        abs_pressure_max_kpa: abs_max,
        abs_pressure_slew_kpa_per_s: abs_slew * 1000.0,
        stale_input_ns: ms_to_ns(stale),
    };
    check_abs_rate_within_gate(&abs, &limits).map_err(|problem| ConfigError::Rule {
        path: shown.into(),
        key: "abs.params_file",
        problem,
    })?;

    // [timeouts]
    let t = &raw.timeouts;
    if !(1..=100).contains(&t.cycles) {
        return Err(invalid(
            "timeouts.cycles",
            f64::from(t.cycles),
            "1..=100 cycle times",
        ));
    }
    for (name, &cycles) in &t.per_message {
        let input = Input::by_name(name).ok_or_else(|| ConfigError::Name {
            path: shown.into(),
            key: "timeouts.per_message",
            value: name.clone(),
            allowed: Input::names(),
        })?;
        if !(1..=100).contains(&cycles) {
            return Err(ConfigError::Invalid {
                path: shown.into(),
                invalid: Invalid {
                    key: "timeouts.per_message",
                    sub: Some(input.def().name),
                    value: f64::from(cycles),
                    allowed: "1..=100 cycle times",
                },
            });
        }
    }
    if !(1..=7).contains(&t.max_delta_counter) {
        return Err(invalid(
            "timeouts.max_delta_counter",
            f64::from(t.max_delta_counter),
            "1..=7 (below half the 4-bit counter range)",
        ));
    }
    if !(1..=100).contains(&t.good_to_valid) {
        return Err(invalid(
            "timeouts.good_to_valid",
            f64::from(t.good_to_valid),
            "1..=100 frames",
        ));
    }
    if t.bad_to_invalid.is_some() {
        return Err(rule(
            "timeouts.bad_to_invalid",
            "no longer exists: a rejected frame never makes an input invalid (nor changes what \
             is accepted next); an input is invalid once no frame was accepted for \
             timeouts.cycles cycle times. Remove the key"
                .into(),
        ));
    }
    let max_age_ms = match t.max_age_ms {
        Some(v) => Some(ms(
            "timeouts.max_age_ms",
            v,
            "at least one loop period, at most 1000 ms",
            period_ms,
            1000.0,
        )?),
        None => None,
    };
    let mut e2e = [E2eConfig::for_message(&messages::BODY_IMU, 3); Input::COUNT];
    for input in Input::ALL {
        let def = input.def();
        let cycles = t.per_message.get(def.name).copied().unwrap_or(t.cycles);
        // Per-tick messages follow the loop rate; the others keep their DBC cycle time.
        let cycle_ns = if per_tick(def) {
            period_ns
        } else {
            u64::from(def.cycle_time_ms) * 1_000_000
        };
        let c = E2eConfig {
            max_delta_counter: t.max_delta_counter,
            // Checked once per tick: never shorter than a cycle plus a period.
            timeout_ns: (cycle_ns * u64::from(cycles)).max(cycle_ns + period_ns),
            // A frame waits up to one loop period in the socket before the tick reads it.
            max_age_ns: max_age_ms.map_or(2 * cycle_ns + period_ns, ms_to_ns),
            good_to_valid: t.good_to_valid,
        };
        c.validate(def).map_err(|e| ConfigError::Rule {
            path: shown.into(),
            key: "timeouts",
            problem: format!("{}: {e}", def.name),
        })?;
        e2e[input as usize] = c;
    }

    // [logging]
    let level = raw.logging.level.trim().to_string();
    if tracing_subscriber::EnvFilter::try_new(&level).is_err() {
        return Err(ConfigError::Name {
            path: shown.into(),
            key: "logging.level",
            value: level,
            allowed: "a tracing filter such as \"info\", \"debug\" or \"chassisd=debug,warn\""
                .into(),
        });
    }
    let logging = LoggingConfig {
        level,
        format: raw.logging.format,
    };

    // [telemetry]
    let tel = raw.telemetry;
    let snapshot_hz = ms(
        "telemetry.snapshot_hz",
        tel.snapshot_hz,
        "1..=100 per second",
        1.0,
        100.0,
    )?;
    if !(16..=1_048_576).contains(&tel.record_capacity) {
        #[allow(clippy::cast_precision_loss)]
        return Err(invalid(
            "telemetry.record_capacity",
            tel.record_capacity as f64,
            "16..=1048576 ticks",
        ));
    }
    let record_file = match tel.record_file {
        Some(p) => {
            let p = dir.join(p);
            if let Some(problem) = output_path_problem(&p, OutputKind::RecordFile) {
                return Err(rule("telemetry.record_file", problem));
            }
            Some(p)
        }
        None => None,
    };
    let status_socket = match tel.status_socket {
        Some(p) => {
            let p = dir.join(p);
            if let Some(problem) = output_path_problem(&p, OutputKind::StatusSocket) {
                return Err(rule("telemetry.status_socket", problem));
            }
            if p.as_os_str().len() >= 108 {
                return Err(rule(
                    "telemetry.status_socket",
                    "path longer than the 107 bytes a Unix socket address holds".into(),
                ));
            }
            Some(p)
        }
        None => None,
    };

    Ok(Config {
        source: source.to_path_buf(),
        can: CanConfig {
            interface: iface,
            bitrate: raw.can.bitrate,
            inputs: on_bus,
        },
        timing: LoopConfig {
            rate_hz: rate,
            period_ns,
            clock: raw.timing.clock,
            sync_timeout_ns: ms_to_ns(sync_timeout_ms),
            realtime,
        },
        vehicle,
        suspension,
        air_valves,
        abs,
        supervisor,
        limits,
        e2e,
        logging,
        telemetry: TelemetryConfig {
            status_socket,
            snapshot_hz,
            record_file,
            record_capacity: tel.record_capacity,
        },
    })
}

/// ARPHRD_CAN: the link type of CAN and vcan interfaces.
const ARPHRD_CAN: u32 = 280;

/// Checks that the interface exists (without opening any socket) and is a CAN interface.
fn check_interface(name: &str) -> Result<(), String> {
    if nix::net::if_::if_nametoindex(name).is_err() {
        return Err("no such network interface".into());
    }
    if let Ok(t) = std::fs::read_to_string(format!("/sys/class/net/{name}/type"))
        && t.trim().parse::<u32>().ok() != Some(ARPHRD_CAN)
    {
        return Err(format!("link type {} is not CAN", t.trim()));
    }
    Ok(())
}

fn load_params<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    toml::from_str(&text).map_err(|e| format!("{}: {}", path.display(), one_line(&e.to_string())))
}

type KeyProblem = (&'static str, String);

fn validate_abs(raw: &RawAbs, dir: &Path, v: &VehicleGeometry) -> Result<AbsConfig, KeyProblem> {
    let key = "abs.params_file";
    let file = || {
        raw.params_file.as_ref().map(|f| dir.join(f)).ok_or((
            key,
            format!("law = \"{}\" needs params_file", raw.law.label()),
        ))
    };
    // The rolling radius is the vehicle's: the ABS parameter files do not repeat it.
    let radius = || {
        v.wheel_radius_m.ok_or((
            key,
            "an ABS law needs a vehicle with wheels (model = \"full_air_braking\")".to_string(),
        ))
    };
    let mut out = AbsConfig {
        law: raw.law,
        rule: None,
        pid: None,
    };
    match raw.law {
        AbsLawKind::PassThrough => {
            if raw.params_file.is_some() {
                return Err((key, "given but law = \"pass-through\"".into()));
            }
        }
        AbsLawKind::RuleBased => {
            let mut c: controllers::abs::RuleAbsConfig =
                load_params(&file()?).map_err(|m| (key, m))?;
            c.wheel_radius_m = radius()?;
            controllers::abs::RuleAbs::new(c).map_err(|e| (key, e.to_string()))?;
            out.rule = Some(c);
        }
        AbsLawKind::PidSlip => {
            let mut c: controllers::abs::AbsPidConfig =
                load_params(&file()?).map_err(|m| (key, m))?;
            c.wheel_radius_m = radius()?;
            if c.fuzzy {
                return Err((
                    key,
                    "fuzzy = true needs the fuzzy supervisor, which chassisd does not run yet"
                        .into(),
                ));
            }
            controllers::abs::AbsPid::new(c, None).map_err(|e| (key, e.to_string()))?;
            out.pid = Some(c);
        }
    }
    Ok(out)
}

/// The ABS laws limit their own command rates, and the safety gate slews ABS_CMD again at
/// `limits.abs_pressure_slew_kpa_per_ms`. A law rate above the gate's lets the gate cut a step
/// the law believes applied, so it is refused:
/// - the PID slip law's anti-windup then integrates against a command that is not applied, and
///   winds up into wheel lock (its rate must also be set: 0 means no limit);
/// - the rule-based law remembers the pressure at which a wheel went unstable and rebuilds
///   towards it, which is wrong when the applied pressure lagged its command.
fn check_abs_rate_within_gate(abs: &AbsConfig, limits: &Limits) -> Result<(), String> {
    let gate = limits.abs_pressure_slew_kpa_per_s;
    let too_fast = |what: String, allowed: &str| {
        format!(
            "{what} exceeds the safety gate's limits.abs_pressure_slew_kpa_per_ms = {} kPa/ms \
             ({gate} kPa/s): the gate would slew a command the law believes applied \
             (allowed: {allowed} <= limits.abs_pressure_slew_kpa_per_ms·1000)",
            gate / 1000.0
        )
    };
    if let Some(rule) = &abs.rule {
        for (key, rate) in [
            ("build_rate_kpa_per_s", rule.build_rate_kpa_per_s),
            ("slow_build_rate_kpa_per_s", rule.slow_build_rate_kpa_per_s),
            ("release_rate_kpa_per_s", rule.release_rate_kpa_per_s),
        ] {
            if rate > gate {
                return Err(too_fast(format!("{key} = {rate} kPa/s"), key));
            }
        }
    }
    let Some(pid) = &abs.pid else {
        return Ok(());
    };
    let rate = pid.pressure_rate_kpa_per_s;
    if rate > 0.0 && rate <= gate {
        return Ok(());
    }
    let law = if rate > 0.0 {
        format!("pressure_rate_kpa_per_s = {rate} kPa/s")
    } else {
        "pressure_rate_kpa_per_s = 0 (no rate limit)".to_string()
    };
    Err(too_fast(law, "0 < pressure_rate_kpa_per_s"))
}

fn validate_valves(raw: &RawValves, dir: &Path) -> Result<ValveConfig, KeyProblem> {
    let key = "air_valves.params_file";
    match raw.law {
        ValveLawKind::Closed => {
            if raw.params_file.is_some() {
                return Err((key, "given but law = \"closed\"".into()));
            }
            Ok(ValveConfig {
                law: ValveLawKind::Closed,
                levelling: None,
            })
        }
        ValveLawKind::Levelling => {
            let f = raw
                .params_file
                .as_ref()
                .ok_or((key, "law = \"levelling\" needs params_file".into()))?;
            let c: controllers::abs::LevellingConfig =
                load_params(&dir.join(f)).map_err(|m| (key, m))?;
            controllers::abs::Levelling::new(c).map_err(|e| (key, e.to_string()))?;
            Ok(ValveConfig {
                law: ValveLawKind::Levelling,
                levelling: Some(c),
            })
        }
    }
}

enum PidProblem {
    Rule(&'static str, String),
    Param(PidConfigError),
}

/// The PID law's parameters, from `pid_file` or an inline `[suspension.pid]`, validated by
/// the controllers crate (output limits are narrowed to the gate's later).
fn validate_pid(raw: &RawSuspension, dir: &Path) -> Result<Option<PidConfig>, PidProblem> {
    match (raw.law, raw.pid, &raw.pid_file) {
        (_, Some(_), Some(_)) => Err(PidProblem::Rule(
            "suspension.pid",
            "give either pid_file or an inline [suspension.pid], not both".into(),
        )),
        (SuspensionLawKind::Pid, inline, file) => {
            let cfg = match (inline, file) {
                (Some(c), None) => c,
                (None, Some(f)) => load_params::<PidConfig>(&dir.join(f))
                    .map_err(|m| PidProblem::Rule("suspension.pid_file", m))?,
                _ => {
                    return Err(PidProblem::Rule(
                        "suspension.pid_file",
                        "law = \"pid\" needs pid_file or an inline [suspension.pid]".into(),
                    ));
                }
            };
            controllers::pid::Pid::new(cfg).map_err(PidProblem::Param)?;
            Ok(Some(cfg))
        }
        (_, None, None) => Ok(None),
        (law, _, _) => Err(PidProblem::Rule(
            "suspension.law",
            format!("PID parameters given but law = \"{}\"", law.label()),
        )),
    }
}

fn load_skyhook(path: &Path) -> Result<SkyhookConfig, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read: {e}"))?;
    toml::from_str(&text).map_err(|e| one_line(&e.to_string()))
}

fn load_geometry(path: &Path) -> Result<VehicleGeometry, String> {
    use plant::params::VehicleParams as V;
    let p = plant::params::load_vehicle(path).map_err(|e| one_line(&e.to_string()))?;
    let name = p.name().to_string();
    Ok(match p {
        V::FullNonlinear(c) => VehicleGeometry {
            name,
            model: "full_nonlinear",
            cg_to_front_m: c.body.cg_to_front_m,
            cg_to_rear_m: c.body.cg_to_rear_m,
            roll_arm_m: c.body.roll_arm_m,
            wheel_radius_m: None,
        },
        V::FullAirBraking(c) => VehicleGeometry {
            name,
            model: "full_air_braking",
            cg_to_front_m: c.body.cg_to_front_m,
            cg_to_rear_m: c.body.cg_to_rear_m,
            roll_arm_m: c.body.roll_arm_m,
            wheel_radius_m: Some(c.wheel.radius_m),
        },
        V::HalfNonlinear(c) => VehicleGeometry {
            name,
            model: "half_nonlinear",
            cg_to_front_m: c.body.cg_to_front_m,
            cg_to_rear_m: c.body.cg_to_rear_m,
            roll_arm_m: 0.0,
            wheel_radius_m: None,
        },
        V::QuarterLinear(_) | V::QuarterHydraulic(_) | V::QuarterNonlinear(_) => VehicleGeometry {
            name,
            model: "quarter",
            cg_to_front_m: 0.0,
            cg_to_rear_m: 0.0,
            roll_arm_m: 0.0,
            wheel_radius_m: None,
        },
    })
}

// ------------------------------------------------------------------------------------------
// The plan (`chassisd check-config`)
// ------------------------------------------------------------------------------------------

/// What the daemon will do with a configuration, for `chassisd check-config`.
#[derive(Debug)]
pub struct Plan<'a>(pub &'a Config);

impl fmt::Display for Plan<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = self.0;
        let t = &c.timing;
        #[allow(clippy::cast_precision_loss)]
        let period_ms = t.period_ns as f64 / 1e6;
        writeln!(f, "configuration {}: OK", c.source.display())?;
        writeln!(f, "bus: {} at {} bit/s", c.can.interface, c.can.bitrate)?;
        write!(
            f,
            "loop: {} Hz ({period_ms:.3} ms), clock {}",
            t.rate_hz,
            t.clock.label()
        )?;
        if t.clock == ClockMode::CanSync {
            #[allow(clippy::cast_precision_loss)]
            let st = t.sync_timeout_ns as f64 / 1e6;
            write!(f, " (one tick per PLANT_SYNC; sync lost after {st:.1} ms)")?;
        }
        writeln!(f)?;
        let rt = &t.realtime;
        if rt.enabled {
            writeln!(
                f,
                "real time: SCHED_FIFO priority {}{}{}{}",
                rt.priority,
                rt.cpu.map_or(String::new(), |c| format!(", CPU {c}")),
                if rt.lock_memory { ", mlockall" } else { "" },
                if rt.cpu_dma_latency {
                    ", cpu_dma_latency 0 us"
                } else {
                    ""
                }
            )?;
        } else {
            writeln!(f, "real time: off (normal scheduling)")?;
        }
        let v = &c.vehicle;
        writeln!(
            f,
            "vehicle: {} ({}; CG to front {} m, to rear {} m, roll arm {} m)",
            v.name, v.model, v.cg_to_front_m, v.cg_to_rear_m, v.roll_arm_m
        )?;
        let fallback = match c.suspension.law {
            SuspensionLawKind::Skyhook => {
                "skyhook -> skyhook on BODY_IMU alone -> passive".to_string()
            }
            SuspensionLawKind::Pid => {
                let p = c.suspension.pid.unwrap_or_else(|| {
                    controllers::pid::PidConfig::from_gains(controllers::pid::ParallelGains {
                        kp: 0.0,
                        ki: 0.0,
                        kd: 0.0,
                    })
                });
                format!(
                    "pid on the body velocity per corner (kp {}, ki {}, kd {}, output {}..{} N) \
                     -> passive",
                    p.kp, p.ki, p.kd, p.output_min, p.output_max
                )
            }
            SuspensionLawKind::Passive => "passive".to_string(),
        };
        writeln!(
            f,
            "controllers: suspension {fallback}; air valves {}; ABS {}",
            c.air_valves.law.label(),
            match c.abs.law {
                AbsLawKind::PassThrough => "pass-through (never modulating)",
                AbsLawKind::RuleBased =>
                    "rule-based (pass-through without wheel speed or reference)",
                AbsLawKind::PidSlip => "pid-slip (pass-through without wheel speed or reference)",
            }
        )?;
        if c.can.inputs != all_inputs() {
            let on: Vec<&str> = c.can.inputs.iter().map(|i| i.def().name).collect();
            writeln!(
                f,
                "plant messages on the bus (can.inputs): {}",
                on.join(", ")
            )?;
        }
        let req: Vec<&str> = c.supervisor.required.iter().map(|i| i.def().name).collect();
        writeln!(f, "required inputs (Active): {}", req.join(", "))?;
        let l = &c.limits;
        writeln!(
            f,
            "safety gate: |force| <= {} N, slew {} N/ms; |valve| <= {}, slew {}/ms; ABS <= {} kPa, \
             slew {} kPa/ms; commands from inputs older than {} ms suppressed",
            l.force_max_n,
            l.force_slew_n_per_s / 1000.0,
            l.valve_max,
            l.valve_slew_per_s / 1000.0,
            l.abs_pressure_max_kpa,
            l.abs_pressure_slew_kpa_per_s / 1000.0,
            l.stale_input_ns / 1_000_000
        )?;
        writeln!(
            f,
            "receive (E2E: timeout / max age / accepted frames to be valid):"
        )?;
        for input in Input::ALL {
            let d = input.def();
            let e = &c.e2e[input as usize];
            #[allow(clippy::cast_precision_loss)]
            let (to, age) = (e.timeout_ns as f64 / 1e6, e.max_age_ns as f64 / 1e6);
            writeln!(
                f,
                "  {:<16} {:#05x} every {:>2} ms  {to:.1} / {age:.1} ms / {}{}",
                d.name,
                d.id,
                d.cycle_time_ms,
                e.good_to_valid,
                if c.supervisor.required.contains(input) {
                    "  required"
                } else {
                    ""
                }
            )?;
        }
        writeln!(f, "transmit:")?;
        for d in crate::io::OUTPUTS {
            let n = c.tx_every(d);
            writeln!(
                f,
                "  {:<18} {:#05x} every {n} tick(s) = {:.3} ms",
                d.name,
                d.id,
                f64::from(n) * period_ms
            )?;
        }
        let load = c.bus_load();
        writeln!(
            f,
            "bus load (worst-case bit stuffing, {} bit per 8-byte frame):",
            busload::frame_bits(8)
        )?;
        for m in &load.messages {
            writeln!(
                f,
                "  {:<18} {:#05x} {} B {:>7.3} ms {:>9.0} bit/s",
                m.def.name, m.def.id, m.def.dlc, m.cycle_time_ms, m.bits_per_second
            )?;
        }
        write!(
            f,
            "  total {:.1} kbit/s = {:.1} % of {} bit/s (budget {:.0} %)",
            load.total_bits_per_second / 1000.0,
            load.utilisation() * 100.0,
            load.bitrate,
            busload::BUDGET * 100.0
        )
    }
}

/// What the daemon makes at a configured path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OutputKind {
    /// The tick recording: a file in an existing directory.
    RecordFile,
    /// The status socket: its directory is made at start if missing.
    StatusSocket,
}

/// Why the daemon could not make its file at `path`, checked before anything starts (so
/// `check-config` catches it too); `None` when it can.
fn output_path_problem(path: &Path, kind: OutputKind) -> Option<String> {
    use nix::unistd::{AccessFlags, access};
    use std::os::unix::ffi::OsStrExt as _;
    let shown = path.display();
    if path.as_os_str().as_bytes().contains(&0) {
        return Some("the path contains a NUL byte".into());
    }
    if path.file_name().is_none() || path.as_os_str().as_bytes().ends_with(b"/") {
        return Some(format!("{shown} names a directory, not a file"));
    }
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if m.is_dir() {
            return Some(format!("{shown} is a directory"));
        }
        let is_socket = std::os::unix::fs::FileTypeExt::is_socket(&m.file_type());
        if kind == OutputKind::StatusSocket && !is_socket {
            return Some(format!("{shown} exists and is not a socket"));
        }
        if kind == OutputKind::RecordFile {
            // An existing file is opened as it is: its directory need not be writable.
            return access(path, AccessFlags::W_OK)
                .is_err()
                .then(|| format!("{shown} is not writable"));
        }
    }
    let parent = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut existing = parent;
    while !existing.exists() {
        if kind == OutputKind::RecordFile {
            return Some(format!("directory {} does not exist", parent.display()));
        }
        match existing.parent() {
            Some(up) if !up.as_os_str().is_empty() => existing = up,
            _ => existing = Path::new("."),
        }
    }
    if !existing.is_dir() {
        return Some(format!("{} is not a directory", existing.display()));
    }
    // A missing status-socket directory is made at start (under systemd it is the unit's
    // RuntimeDirectory, made before the daemon runs, by then with the service's rights): only
    // an existing one is checked for writing here. Making it can still fail at start, and
    // then the daemon exits 78 naming the path before anything is sent.
    if existing == parent && access(parent, AccessFlags::W_OK | AccessFlags::X_OK).is_err() {
        return Some(format!("directory {} is not writable", parent.display()));
    }
    None
}
