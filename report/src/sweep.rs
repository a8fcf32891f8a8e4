//! Sweeps: a grid of closed-loop runs, run in parallel, one JSON file per run, sharded.
//!
//! A grid file (`configs/sweeps/*.toml`, paths relative to it) lists base scenarios and, per
//! base, the values to cross: controllers × roads × speeds × surfaces × sensor
//! configurations. [`Grid::load`] checks every file and value once and expands the grid into
//! [`RunPoint`]s in a fixed order — bases in file order, then controllers, roads, speeds,
//! surfaces and sensor configurations, each in the order written — each with a stable key
//! built from its coordinates (`quarter_bump.skyhook.iso8608_class_c.v20.dry_asphalt.noisy`).
//! The key names the result file, so it does not depend on how the grid is split.
//!
//! ```toml
//! name = "example"
//!
//! [controllers]
//! passive = {}                                                   # law = key, no file
//! abs_pid = { config = "../controllers/abs_pid_seed000.toml" }
//! sky = { law = "skyhook", config = "../controllers/skyhook_active.toml" }
//!
//! [sensor_faults.noisy]                # a `[sensors]` table of a scenario file
//! body_imu = { noise_std = 0.05 }
//!
//! [[base]]
//! key = "quarter_bump"                 # first part of the run keys
//! scenario = "../scenarios/seed001_quarter_bump.toml"
//! vehicle = "../vehicles/seed001_quarter.toml"   # optional: replaces the scenario's
//! duration_s = 6.0                     # optional: replaces the scenario's
//! controllers = ["passive", "sky"]     # keys of [controllers]
//! roads = ["../roads/seed001_bump.toml", "../roads/iso8608_class_c.toml"]  # default: its own
//! speeds_mps = [10.0, 20.0]            # road speed, or initial speed of a braking event
//! surfaces = ["dry_asphalt", "snow"]   # default: its own
//! sensor_faults = ["none", "noisy"]    # "none": perfect sensors; default ["none"]
//! ```
//!
//! Controller laws: `passive`, `abs_pid` and `abs_rule_based` (the ABS adapters of
//! [`crate::laws`]), and every suspension law of [`crate::suspension::build_law`].
//!
//! [`run_points`] runs points in parallel on the rayon pool and writes
//! `<out>/runs/<key>.json` ([`RunRecord`]: the grid point and the run's metrics, or the error
//! of a run that failed) as each finishes. A run that fails (a law that does not apply, a stop
//! that never completes, a panic) is recorded and the sweep goes on. [`Shard`] `i/n` selects the
//! points whose index `mod n == i`, so the array jobs of a cluster scheduler can split a grid
//! among themselves with no coordinator; [`Index`] summarises the result files of a grid
//! (`index.json`, `summary.csv`) and lists the points still missing.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use plant::params::{VehicleParams, load_vehicle};
use plant::road::{RoadConfig, Speed};
use plant::scenario::{ControlLaw, Passive, RunMetrics, Scenario, SurfaceName, run};
use plant::sensors::SensorConfig;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::laws::{AbsPidLaw, RuleAbsLaw};

/// Name of the always-available sensor configuration: perfect sensors.
pub const NO_FAULT: &str = "none";

/// Laws this module builds itself; every other name goes to
/// [`crate::suspension::build_law`].
pub const ABS_LAWS: [&str; 2] = ["abs_pid", "abs_rule_based"];

/// A grid file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridFile {
    /// Name of the sweep.
    pub name: String,
    /// Controllers by key.
    #[serde(default)]
    pub controllers: BTreeMap<String, ControllerSpec>,
    /// Sensor configurations by key (the `[sensors]` table of a scenario file); `"none"` is
    /// always available and means perfect sensors.
    #[serde(default)]
    pub sensor_faults: BTreeMap<String, SensorConfig>,
    /// The base scenarios and what to cross on each.
    #[serde(rename = "base")]
    pub bases: Vec<BaseSpec>,
}

/// A controller of a grid.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Law name (default: the controller's key).
    #[serde(default)]
    pub law: Option<String>,
    /// Configuration file, relative to the grid file.
    #[serde(default)]
    pub config: Option<PathBuf>,
}

/// A base scenario of a grid and the values crossed on it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseSpec {
    /// First part of the run keys.
    pub key: String,
    /// Scenario file, relative to the grid file.
    pub scenario: PathBuf,
    /// Replaces the scenario's vehicle.
    #[serde(default)]
    pub vehicle: Option<PathBuf>,
    /// Replaces the scenario's duration, s.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Controller keys.
    pub controllers: Vec<String>,
    /// Road files (default: the scenario's road).
    #[serde(default)]
    pub roads: Vec<PathBuf>,
    /// Speeds, m/s: the road speed, and for a braking scenario the speed at brake onset
    /// (default: the scenario's).
    #[serde(default)]
    pub speeds_mps: Vec<f64>,
    /// Surfaces (default: the scenario's).
    #[serde(default)]
    pub surfaces: Vec<SurfaceName>,
    /// Sensor configuration keys (default: `["none"]`).
    #[serde(default)]
    pub sensor_faults: Vec<String>,
}

/// One run of a grid: its coordinates as the grid file names them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunPoint {
    /// Position in the expanded grid (0-based).
    pub index: usize,
    /// Stable key; the result file is `runs/<key>.json`.
    pub key: String,
    /// Base key.
    pub base: String,
    /// Scenario file, as written in the grid.
    pub scenario: PathBuf,
    /// Vehicle name.
    pub vehicle: String,
    /// Controller key.
    pub controller: String,
    /// Law name.
    pub law: String,
    /// Road file, as written in the grid (or in the scenario).
    pub road: PathBuf,
    /// Road speed, or speed at brake onset, m/s.
    pub speed_mps: f64,
    /// Surface.
    pub surface: SurfaceName,
    /// Sensor configuration key.
    pub sensor_fault: String,
    /// Simulated time, s.
    pub duration_s: f64,
}

/// The result file of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    /// The grid point.
    pub point: RunPoint,
    /// The metrics of a completed run.
    pub metrics: Option<RunMetrics>,
    /// Why the run failed.
    pub error: Option<String>,
}

/// A subset of a grid: the points with `index % count == index_of_shard`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// The whole grid.
    pub const ALL: Self = Self { index: 0, count: 1 };

    /// True when the point at `index` belongs to this shard.
    #[must_use]
    pub fn contains(self, index: usize) -> bool {
        index % self.count == self.index
    }
}

impl FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        let bad = || Error::Shard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A controller resolved against the grid file.
#[derive(Debug, Clone)]
struct Controller {
    law: String,
    config: Option<PathBuf>,
}

/// A loaded base: the scenario with the base's vehicle and duration applied.
#[derive(Debug, Clone)]
struct Base {
    scenario: Scenario,
}

/// What a point needs beyond its coordinates.
#[derive(Debug, Clone)]
struct PointSource {
    base: usize,
    road: Option<usize>,
}

/// A loaded, checked and expanded grid.
#[derive(Debug, Clone)]
pub struct Grid {
    /// The file as written.
    pub file: GridFile,
    /// Where it was read from.
    pub path: PathBuf,
    /// Every run, in grid order.
    pub points: Vec<RunPoint>,
    bases: Vec<Base>,
    roads: Vec<RoadConfig>,
    controllers: BTreeMap<String, Controller>,
    sources: Vec<PointSource>,
}

/// A file-name-safe key part ([`crate::plots::slug`]; `x` when nothing is left).
fn key_part(s: &str) -> String {
    let out = crate::plots::slug(s);
    if out.is_empty() { "x".to_string() } else { out }
}

/// `v20`, `v12p5`, `v21p6`: a speed as a key part (shortest exact decimal form).
fn speed_part(v: f64) -> String {
    format!("v{v}").replace('.', "p").replace('-', "m")
}

fn surface_part(s: SurfaceName) -> &'static str {
    match s {
        SurfaceName::DryAsphalt => "dry_asphalt",
        SurfaceName::WetAsphalt => "wet_asphalt",
        SurfaceName::WetEarth => "wet_earth",
        SurfaceName::Snow => "snow",
    }
}

fn file_stem(p: &Path) -> String {
    key_part(
        &p.file_stem()
            .map(|s| s.to_string_lossy())
            .unwrap_or_default(),
    )
}

impl Grid {
    /// Reads a grid file, loads every scenario, vehicle and road it names, checks every
    /// value, builds each controller once on each base it is listed for, and expands the
    /// grid.
    ///
    /// # Errors
    /// The first problem found, naming the file and key.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, Error> {
        let path = path.as_ref().to_path_buf();
        let text = std::fs::read_to_string(&path).map_err(|source| Error::Io {
            path: path.clone(),
            source,
        })?;
        let file: GridFile = toml::from_str(&text).map_err(|source| Error::Parse {
            path: path.clone(),
            source,
        })?;
        Self::from_file(file, path)
    }

    /// Checks and expands a parsed grid file; relative paths are taken from `path`'s directory.
    ///
    /// # Errors
    /// As [`Grid::load`].
    #[allow(clippy::too_many_lines)]
    pub fn from_file(file: GridFile, path: PathBuf) -> Result<Self, Error> {
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let invalid = |key: String, message: &str| Error::InvalidKey {
            path: path.clone(),
            key,
            message: message.to_string(),
        };
        if file.bases.is_empty() {
            return Err(invalid("base".into(), "needs at least one [[base]]"));
        }
        let mut controllers = BTreeMap::new();
        for (key, spec) in &file.controllers {
            controllers.insert(
                key.clone(),
                Controller {
                    law: spec.law.clone().unwrap_or_else(|| key.clone()),
                    config: spec.config.as_ref().map(|c| dir.join(c)),
                },
            );
        }
        for (name, s) in &file.sensor_faults {
            if name == NO_FAULT {
                return Err(invalid(
                    format!("sensor_faults.{name}"),
                    "is reserved for perfect sensors",
                ));
            }
            s.validate().map_err(|source| Error::Sensors {
                name: name.clone(),
                source,
            })?;
        }
        let mut road_paths: Vec<PathBuf> = Vec::new();
        let mut roads: Vec<RoadConfig> = Vec::new();
        let mut bases = Vec::new();
        let mut points = Vec::new();
        let mut sources = Vec::new();
        let mut keys = BTreeSet::new();
        let mut base_keys = BTreeSet::new();
        for (b, spec) in file.bases.iter().enumerate() {
            let at = |k: &str| format!("base[{b}].{k}");
            if !base_keys.insert(spec.key.clone()) {
                return Err(invalid(at("key"), "is used by another base"));
            }
            let mut scenario =
                Scenario::load(dir.join(&spec.scenario)).map_err(|source| Error::BaseScenario {
                    base: spec.key.clone(),
                    source: Box::new(source),
                })?;
            if let Some(v) = &spec.vehicle {
                let vp = dir.join(v);
                scenario.vehicle = load_vehicle(&vp).map_err(|source| Error::BaseVehicle {
                    base: spec.key.clone(),
                    path: vp,
                    source: Box::new(source),
                })?;
                if scenario.file.braking.is_some()
                    && !matches!(scenario.vehicle, VehicleParams::FullAirBraking(_))
                {
                    return Err(invalid(
                        at("vehicle"),
                        "the scenario brakes: needs a vehicle with longitudinal dynamics",
                    ));
                }
            }
            if let Some(d) = spec.duration_s {
                if !(d.is_finite() && d > 0.0 && d <= 3600.0) {
                    return Err(invalid(at("duration_s"), "must be in (0, 3600] s"));
                }
                scenario.file.duration_s = d;
            }
            if spec.controllers.is_empty() {
                return Err(invalid(at("controllers"), "needs at least one controller"));
            }
            for c in &spec.controllers {
                let ctl = controllers
                    .get(c)
                    .ok_or_else(|| invalid(at("controllers"), &format!("no controller {c:?}")))?;
                build_law(ctl, &scenario).map_err(|message| Error::BaseController {
                    base: spec.key.clone(),
                    controller: c.clone(),
                    message,
                })?;
            }
            for v in &spec.speeds_mps {
                if !(v.is_finite() && *v > 0.0 && *v <= 80.0) {
                    return Err(invalid(at("speeds_mps"), "speeds must be in (0, 80] m/s"));
                }
            }
            let faults: Vec<String> = if spec.sensor_faults.is_empty() {
                vec![NO_FAULT.to_string()]
            } else {
                spec.sensor_faults.clone()
            };
            for f in &faults {
                if f != NO_FAULT && !file.sensor_faults.contains_key(f) {
                    return Err(invalid(
                        at("sensor_faults"),
                        &format!("no [sensor_faults.{f}] (and not \"{NO_FAULT}\")"),
                    ));
                }
            }
            // Roads: (index into `roads`, or the scenario's own), name as written.
            let mut base_roads: Vec<(Option<usize>, PathBuf)> = Vec::new();
            if spec.roads.is_empty() {
                base_roads.push((None, scenario.file.road.clone()));
            }
            for r in &spec.roads {
                let rp = dir.join(r);
                let i = if let Some(i) = road_paths.iter().position(|p| *p == rp) {
                    i
                } else {
                    let cfg = RoadConfig::load(&rp).map_err(|source| Error::Road {
                        path: rp.clone(),
                        source: Box::new(source),
                    })?;
                    road_paths.push(rp);
                    roads.push(cfg);
                    roads.len() - 1
                };
                base_roads.push((Some(i), r.clone()));
            }
            let speeds: Vec<Option<f64>> = if spec.speeds_mps.is_empty() {
                vec![None]
            } else {
                spec.speeds_mps.iter().copied().map(Some).collect()
            };
            let surfaces = if spec.surfaces.is_empty() {
                vec![scenario.file.surface]
            } else {
                spec.surfaces.clone()
            };
            for c in &spec.controllers {
                for (road_index, road_name) in &base_roads {
                    for speed in &speeds {
                        let speed_mps = speed.unwrap_or_else(|| match scenario.file.braking {
                            Some(br) => br.initial_speed_mps,
                            None => road_index
                                .map_or(scenario.road.speed, |i| roads[i].speed)
                                .mps(),
                        });
                        for &surface in &surfaces {
                            for fault in &faults {
                                let key = [
                                    key_part(&spec.key),
                                    key_part(c),
                                    file_stem(road_name),
                                    speed_part(speed_mps),
                                    surface_part(surface).to_string(),
                                    key_part(fault),
                                ]
                                .join(".");
                                if !keys.insert(key.clone()) {
                                    return Err(invalid(
                                        at("key"),
                                        &format!("two runs would share the key {key}"),
                                    ));
                                }
                                points.push(RunPoint {
                                    index: points.len(),
                                    key,
                                    base: spec.key.clone(),
                                    scenario: spec.scenario.clone(),
                                    vehicle: scenario.vehicle.name().to_string(),
                                    controller: c.clone(),
                                    law: controllers[c].law.clone(),
                                    road: road_name.clone(),
                                    speed_mps,
                                    surface,
                                    sensor_fault: fault.clone(),
                                    duration_s: scenario.file.duration_s,
                                });
                                sources.push(PointSource {
                                    base: b,
                                    road: *road_index,
                                });
                            }
                        }
                    }
                }
            }
            bases.push(Base { scenario });
        }
        Ok(Self {
            file,
            path,
            points,
            bases,
            roads,
            controllers,
            sources,
        })
    }

    /// The points of a shard, in grid order.
    #[must_use]
    pub fn shard(&self, shard: Shard) -> Vec<&RunPoint> {
        self.points
            .iter()
            .filter(|p| shard.contains(p.index))
            .collect()
    }

    /// The scenario of a point: its base with the point's road, speed, surface and sensors.
    ///
    /// # Panics
    /// If `point` is not one of this grid's points.
    #[must_use]
    pub fn scenario(&self, point: &RunPoint) -> Scenario {
        let src = &self.sources[point.index];
        let mut s = self.bases[src.base].scenario.clone();
        if let Some(r) = src.road {
            s.road = self.roads[r].clone();
        }
        s.road.speed = Speed::Mps(point.speed_mps);
        if let Some(b) = &mut s.file.braking {
            b.initial_speed_mps = point.speed_mps;
        }
        s.file.surface = point.surface;
        s.file.sensors = if point.sensor_fault == NO_FAULT {
            SensorConfig::default()
        } else {
            self.file.sensor_faults[&point.sensor_fault].clone()
        };
        s.file.name = format!("{} [{}]", s.file.name, point.key);
        s
    }

    /// Runs one point (the runner is deterministic: the same point gives the same record).
    /// A law that cannot be built, a run that fails and a run that panics are all recorded
    /// as the record's error, so one bad point never stops a sweep.
    #[must_use]
    pub fn run_point(&self, point: &RunPoint) -> RunRecord {
        let scenario = self.scenario(point);
        let attempt = || {
            build_law(&self.controllers[&point.controller], &scenario).and_then(|mut law| {
                run(&scenario, law.as_mut())
                    .map(|r| r.metrics)
                    .map_err(|e| e.to_string())
            })
        };
        // Nothing shared is mutated in a run: unwinding out of it leaves no broken state.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(attempt))
            .unwrap_or_else(|payload| {
                let msg = payload
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(no message)".to_string());
                Err(format!("panicked: {msg}"))
            });
        let (metrics, error) = match outcome {
            Ok(m) => (Some(m), None),
            Err(e) => (None, Some(e)),
        };
        RunRecord {
            point: point.clone(),
            metrics,
            error,
        }
    }
}

/// Builds the law a controller names for a scenario.
fn build_law(c: &Controller, scenario: &Scenario) -> Result<Box<dyn ControlLaw>, String> {
    let config = c.config.as_deref();
    let need =
        || config.ok_or_else(|| format!("law {:?} needs a config file (`config = ...`)", c.law));
    match c.law.as_str() {
        "passive" => Ok(Box::new(Passive)),
        "abs_pid" => AbsPidLaw::new(need()?, &scenario.vehicle)
            .map(|l| Box::new(l) as Box<dyn ControlLaw>)
            .map_err(|e| e.to_string()),
        "abs_rule_based" => RuleAbsLaw::new(need()?, &scenario.vehicle)
            .map(|l| Box::new(l) as Box<dyn ControlLaw>)
            .map_err(|e| e.to_string()),
        other => crate::suspension::build_law(other, config, scenario).map_err(|e| e.to_string()),
    }
}

/// Where the record of a point goes under an output directory.
#[must_use]
pub fn record_path(out_dir: &Path, key: &str) -> PathBuf {
    out_dir.join("runs").join(format!("{key}.json"))
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a reader (or a shard
/// killed mid-write) never leaves a partial file under the final name.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Writes a record as pretty JSON to `runs/<key>.json` under `out_dir`; returns the path.
///
/// # Errors
/// [`Error::Io`], [`Error::Json`].
pub fn write_record(out_dir: &Path, record: &RunRecord) -> Result<PathBuf, Error> {
    let path = record_path(out_dir, &record.point.key);
    let mut text = serde_json::to_vec_pretty(record).map_err(|source| Error::Json {
        path: path.clone(),
        source,
    })?;
    text.push(b'\n');
    write_atomic(&path, &text)?;
    Ok(path)
}

/// Runs `points` in parallel on the current rayon pool, writing each record under `out_dir`
/// as it finishes and calling `on_done` with it (from the worker thread). Returns the records
/// in the order of `points`.
///
/// # Errors
/// The first record that could not be written. Failed runs are records, not errors.
pub fn run_points(
    grid: &Grid,
    points: &[&RunPoint],
    out_dir: &Path,
    on_done: &(dyn Fn(&RunRecord) + Sync),
) -> Result<Vec<RunRecord>, Error> {
    points
        .par_iter()
        .map(|p| {
            let record = grid.run_point(p);
            write_record(out_dir, &record)?;
            on_done(&record);
            Ok(record)
        })
        .collect()
}

/// The headline figures of a run, for the index and the summary table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Headline {
    /// ISO 2631-1 Wk-weighted RMS body acceleration, m/s².
    pub weighted_rms_mps2: f64,
    /// Peak |body acceleration|, m/s².
    pub peak_accel_mps2: f64,
    /// Largest peak suspension travel over the corners, m.
    pub travel_peak_m: f64,
    /// Largest dynamic/static tire-load ratio over the corners.
    pub tire_load_ratio: f64,
    /// Largest peak actuator force over the corners, N.
    pub force_peak_n: f64,
    /// Stopping distance, m (braking runs).
    pub stopping_distance_m: Option<f64>,
    /// Friction floor `v0²/(2·μ·g)`, m (braking runs).
    pub distance_floor_m: Option<f64>,
}

impl Headline {
    /// From a run's metrics.
    #[must_use]
    pub fn of(m: &RunMetrics) -> Self {
        let max = |f: &dyn Fn(&plant::scenario::CornerMetrics) -> f64| {
            m.corners.iter().map(f).fold(0.0, f64::max)
        };
        Self {
            weighted_rms_mps2: m.ride.weighted_rms_mps2,
            peak_accel_mps2: m.ride.peak_accel_mps2,
            travel_peak_m: max(&|c| c.travel_peak_m),
            tire_load_ratio: max(&|c| c.tire_load_ratio),
            force_peak_n: max(&|c| c.force_peak_n),
            stopping_distance_m: m.braking.as_ref().map(|b| b.stopping_distance_m),
            distance_floor_m: m.braking.as_ref().map(|b| b.distance_floor_m),
        }
    }
}

/// One line of the index.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IndexEntry {
    /// The grid point.
    pub point: RunPoint,
    /// Result file, relative to the output directory.
    pub file: PathBuf,
    /// Headline figures of a completed run.
    pub headline: Option<Headline>,
    /// Why the run failed.
    pub error: Option<String>,
}

/// The summary of a sweep's result files.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Index {
    /// Grid name.
    pub grid: String,
    /// Points in the whole grid.
    pub runs_in_grid: usize,
    /// The shard this index covers (`None`: the whole grid).
    pub shard: Option<String>,
    /// Points of the shard with a result file.
    pub completed: usize,
    /// Of those, runs that failed.
    pub failed: usize,
    /// Keys of the shard's points without a result file.
    pub missing: Vec<String>,
    /// The results, in grid order.
    pub runs: Vec<IndexEntry>,
}

impl Index {
    /// The index of in-memory records of a shard.
    #[must_use]
    pub fn of_records(grid: &Grid, shard: Shard, records: &[RunRecord]) -> Self {
        let by_key: BTreeMap<&str, &RunRecord> =
            records.iter().map(|r| (r.point.key.as_str(), r)).collect();
        let mut runs = Vec::new();
        let mut missing = Vec::new();
        for p in grid.shard(shard) {
            match by_key.get(p.key.as_str()) {
                Some(r) => runs.push(IndexEntry {
                    point: p.clone(),
                    file: record_path(Path::new(""), &p.key),
                    headline: r.metrics.as_ref().map(Headline::of),
                    error: r.error.clone(),
                }),
                None => missing.push(p.key.clone()),
            }
        }
        Self {
            grid: grid.file.name.clone(),
            runs_in_grid: grid.points.len(),
            shard: (shard != Shard::ALL).then(|| shard.to_string()),
            completed: runs.len(),
            failed: runs.iter().filter(|r| r.error.is_some()).count(),
            missing,
            runs,
        }
    }

    /// The index of the result files found under `out_dir` for the whole grid (e.g. after
    /// every shard of an array job has finished).
    ///
    /// # Errors
    /// [`Error::Io`] or [`Error::Json`] for a result file that cannot be read; a
    /// file whose point differs from the grid's is [`Error::InvalidKey`].
    pub fn of_files(grid: &Grid, out_dir: &Path) -> Result<Self, Error> {
        #[derive(Deserialize)]
        struct Stored {
            point: RunPoint,
            metrics: Option<serde_json::Value>,
            error: Option<String>,
        }
        let mut runs = Vec::new();
        let mut missing = Vec::new();
        for p in &grid.points {
            let path = record_path(out_dir, &p.key);
            let text = match std::fs::read(&path) {
                Ok(t) => t,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    missing.push(p.key.clone());
                    continue;
                }
                Err(source) => return Err(Error::Io { path, source }),
            };
            let stored: Stored = serde_json::from_slice(&text).map_err(|source| Error::Json {
                path: path.clone(),
                source,
            })?;
            if stored.point != *p {
                return Err(Error::InvalidKey {
                    path,
                    key: "point".into(),
                    message: "was written for a different grid point (the grid file changed?)"
                        .into(),
                });
            }
            let headline = match stored.metrics {
                Some(v) => Some(headline_of_json(&v).ok_or_else(|| Error::InvalidKey {
                    path: path.clone(),
                    key: "metrics".into(),
                    message: "lacks the ride or corner figures".into(),
                })?),
                None => None,
            };
            runs.push(IndexEntry {
                point: p.clone(),
                file: record_path(Path::new(""), &p.key),
                headline,
                error: stored.error,
            });
        }
        Ok(Self {
            grid: grid.file.name.clone(),
            runs_in_grid: grid.points.len(),
            shard: None,
            completed: runs.len(),
            failed: runs.iter().filter(|r| r.error.is_some()).count(),
            missing,
            runs,
        })
    }

    /// The index as pretty JSON.
    #[must_use]
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("the index is plain data");
        s.push('\n');
        s
    }

    /// The completed runs as CSV: coordinates, then headline figures (empty when absent).
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "index,key,base,controller,law,road,speed_mps,surface,sensor_fault,status,\
             weighted_rms_mps2,peak_accel_mps2,travel_peak_m,tire_load_ratio,force_peak_n,\
             stopping_distance_m,distance_floor_m\n",
        );
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        for r in &self.runs {
            let p = &r.point;
            let _ = write!(
                s,
                "{},{},{},{},{},{},{},{},{},{}",
                p.index,
                p.key,
                csv_field(&p.base),
                csv_field(&p.controller),
                csv_field(&p.law),
                csv_field(&p.road.display().to_string()),
                p.speed_mps,
                surface_part(p.surface),
                csv_field(&p.sensor_fault),
                if r.error.is_some() { "failed" } else { "ok" },
            );
            match &r.headline {
                Some(h) => {
                    let _ = writeln!(
                        s,
                        ",{},{},{},{},{},{},{}",
                        h.weighted_rms_mps2,
                        h.peak_accel_mps2,
                        h.travel_peak_m,
                        h.tire_load_ratio,
                        h.force_peak_n,
                        opt(h.stopping_distance_m),
                        opt(h.distance_floor_m)
                    );
                }
                None => s.push_str(",,,,,,,\n"),
            }
        }
        s
    }

    /// Writes `index.json` and `summary.csv` (whole grid) or `index-shard-<i>-of-<n>.json`
    /// and `summary-shard-<i>-of-<n>.csv` (a shard) under `out_dir`; returns their paths.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn write(&self, out_dir: &Path, shard: Shard) -> Result<Vec<PathBuf>, Error> {
        let suffix = if shard == Shard::ALL {
            String::new()
        } else {
            format!("-shard-{}-of-{}", shard.index, shard.count)
        };
        let json = out_dir.join(format!("index{suffix}.json"));
        let csv = out_dir.join(format!("summary{suffix}.csv"));
        write_atomic(&json, self.to_json().as_bytes())?;
        write_atomic(&csv, self.to_csv().as_bytes())?;
        Ok(vec![json, csv])
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Headline figures from a stored metrics object (as [`Headline::of`]).
fn headline_of_json(m: &serde_json::Value) -> Option<Headline> {
    let ride = m.get("ride")?;
    let f = |v: &serde_json::Value, k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    let corners = m.get("corners")?.as_array()?;
    let max = |k: &str| corners.iter().filter_map(|c| f(c, k)).fold(0.0, f64::max);
    let braking = m.get("braking").filter(|b| !b.is_null());
    Some(Headline {
        weighted_rms_mps2: f(ride, "weighted_rms_mps2")?,
        peak_accel_mps2: f(ride, "peak_accel_mps2")?,
        travel_peak_m: max("travel_peak_m"),
        tire_load_ratio: max("tire_load_ratio"),
        force_peak_n: max("force_peak_n"),
        stopping_distance_m: braking.and_then(|b| f(b, "stopping_distance_m")),
        distance_floor_m: braking.and_then(|b| f(b, "distance_floor_m")),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_indices() {
        let shards: Vec<Shard> = (0..3).map(|i| format!("{i}/3").parse().unwrap()).collect();
        for k in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.contains(k)).count(), 1);
        }
        assert!(Shard::ALL.contains(7));
        for bad in ["3/3", "1/0", "1", "a/2", "-1/2", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        assert_eq!("2/5".parse::<Shard>().unwrap().to_string(), "2/5");
    }

    #[test]
    fn key_parts_are_file_name_safe() {
        assert_eq!(key_part("Sky hook/2"), "sky_hook_2");
        assert_eq!(key_part("--"), "x");
        assert_eq!(speed_part(20.0), "v20");
        assert_eq!(speed_part(21.6), "v21p6");
        assert_eq!(
            file_stem(Path::new("../roads/iso8608_class_c.toml")),
            "iso8608_class_c"
        );
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
