//! Suspension control laws in the loop and the suspension seed tables (seeds 001–004).
//!
//! [`build_law`] turns a law name, its configuration file and a scenario (for the vehicle)
//! into a [`ControlLaw`] for the in-process runner: passive, PID (seed 003 Ziegler–Nichols,
//! seed 004 root locus), skyhook / groundhook / hybrid, LQR (quarter, full car), MPC (quarter,
//! full car; seed 002) and BSMC (quarter, half, full car; seed 001). Every adapter sees only
//! what a controller on the bus sees: the sensor frames, turned into the plant quantities the
//! `controllers` laws take by the [`observer`], plus the forces it commanded itself.
//!
//! Adapter files are the laws' own configuration files. A PID loop file
//! (`configs/controllers/pid_*_loop.toml`) names the gains file and says what the PID measures
//! and how its output becomes a force (the seeds' PIDs are written for other signals than a
//! force actuator's; see [`PidLoopConfig`]). Any adapter file may carry an `[observer]` table
//! ([`ObserverConfig`]); without it the observer's documented defaults apply.
//!
//! The seed tables live in [`tables`]; their published figures in `configs/published/`.

pub mod observer;
pub mod tables;

use std::path::{Path, PathBuf};

use controllers::Controller;
use controllers::bsmc::{Bsmc, BsmcConfig, BsmcInput, BsmcState};
use controllers::lqr::{FullCarLqr, LqrConfig, QuarterCarLqr, full_car_state, quarter_car_state};
use controllers::mpc::{
    ExtraOutput, Mpc, MpcConfig, MpcInput, MpcState, full_car_model, quarter_car_model,
};
use controllers::pid::{Pid, PidConfig, PidInput, PidState, ZieglerNicholsPidConfig};
use controllers::skyhook::{CornerVelocities, Skyhook, SkyhookConfig};
use controllers::tuning::{CriticalPoint, CriticalSearchConfig, TrialRecord, find_critical_gain};
use plant::models::QuarterCar;
use plant::params::{FullBodyParams, QuarterLinearParams, VehicleParams};
use plant::scenario::{Commands, ControlLaw, Passive, Scenario, SensorFrames};
use serde::Deserialize;

pub use observer::{Observer, ObserverConfig};

use crate::Error;

/// The law names [`build_law`] accepts.
#[must_use]
pub fn law_names() -> &'static [&'static str] {
    &[
        "passive",
        "pid",
        "skyhook",
        "groundhook",
        "hybrid",
        "lqr",
        "mpc",
        "bsmc",
    ]
}

/// Reads a TOML file as a table.
pub(crate) fn read_table(path: &Path) -> Result<toml::Table, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    toml::from_str(&text).map_err(|source| Error::Parse {
        path: path.to_path_buf(),
        source,
    })
}

/// Typed from a table, the error naming the file.
pub(crate) fn typed<T: serde::de::DeserializeOwned>(
    t: toml::Table,
    path: &Path,
) -> Result<T, Error> {
    T::deserialize(toml::Value::Table(t)).map_err(|source| Error::Parse {
        path: path.to_path_buf(),
        source,
    })
}

/// An adapter file: the law's configuration plus the optional `[observer]` table.
fn law_file<T: serde::de::DeserializeOwned>(path: &Path) -> Result<(T, ObserverConfig), Error> {
    let mut t = read_table(path)?;
    let obs = match t.remove("observer") {
        Some(toml::Value::Table(o)) => typed(o, path)?,
        Some(_) => {
            return Err(Error::Invalid {
                path: path.to_path_buf(),
                what: "observer must be a table".into(),
            });
        }
        None => ObserverConfig::default(),
    };
    Ok((typed(t, path)?, obs))
}

fn config_err(path: &Path, e: impl Into<controllers::ConfigError>) -> Error {
    Error::Config {
        path: path.to_path_buf(),
        source: e.into(),
    }
}

/// The linear quarter car a quarter-car LQR or MPC is designed on: the vehicle's own for a
/// linear or hydraulic quarter car; for seed 001's nonlinear quarter car its linearisation at
/// static equilibrium (the cubic spring term vanishes there, the piecewise damper becomes
/// the mean of its extension and compression rates).
fn design_quarter_car(v: &VehicleParams) -> Option<QuarterCar> {
    let p = match v {
        VehicleParams::QuarterLinear(p) => p.clone(),
        VehicleParams::QuarterHydraulic(p) => QuarterLinearParams {
            name: p.name.clone(),
            gravity_mps2: p.gravity_mps2,
            car: p.car,
        },
        VehicleParams::QuarterNonlinear(p) => QuarterLinearParams {
            name: p.name.clone(),
            gravity_mps2: p.gravity_mps2,
            car: plant::params::QuarterCarParams {
                sprung_mass_kg: p.sprung_mass_kg,
                unsprung_mass_kg: p.corner.unsprung_mass_kg,
                spring_n_per_m: p.corner.spring_linear_n_per_m,
                damper_ns_per_m: 0.5
                    * (p.corner.damper_extension_ns_per_m + p.corner.damper_compression_ns_per_m),
                tire_stiffness_n_per_m: p.corner.tire_stiffness_n_per_m,
                tire_damping_ns_per_m: p.corner.tire_damping_ns_per_m,
            },
        },
        _ => return None,
    };
    QuarterCar::new(&p).ok()
}

fn is_quarter(v: &VehicleParams) -> bool {
    matches!(
        v,
        VehicleParams::QuarterLinear(_)
            | VehicleParams::QuarterHydraulic(_)
            | VehicleParams::QuarterNonlinear(_)
    )
}

/// What a PID measures (its setpoint is 0; error `e = −y`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PidMeasured {
    /// Suspension travel `d = zs − zu` (seed 003's loop: the PID holds the suspension).
    Travel,
    /// Body displacement relative to the road under the wheel, `zs − zr = d + (zu − zr)`
    /// (seed 004: "the reference is the road profile", so the error is `zr − zs`).
    BodyToRoad,
    /// Body displacement from its static position (estimated).
    Body,
    /// Body heave acceleration as BODY_IMU reports it (seed 002: "the output quantity of
    /// interest is the car body acceleration", error `e = a_ref − a`, `a_ref = 0`). On a
    /// quarter car this is the body's acceleration; on a half or full car the heave at the
    /// centre of gravity stands for every corner.
    BodyAccel,
}

/// Ziegler–Nichols search on the loop the adapter itself closes (see [`PidLoopConfig`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InLoopTuning {
    /// Bisection settings; gains in the loop's units (force per unit of measurement).
    pub search: CriticalSearchConfig,
    /// Setpoint step that excites each trial, in the measured signal's unit.
    pub setpoint_step: f64,
    /// Length of each trial, s.
    pub horizon_s: f64,
}

/// The loop section of a PID loop file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidLoopConfig {
    /// The measured signal.
    pub measured: PidMeasured,
    /// Actuator force per unit of PID output, N (the seeds' PIDs output a displacement-like
    /// command; see the loop files for the reading of each).
    pub force_per_unit_n: f64,
    /// Find `Kcr`/`Pcr` on this loop (P-only, closed through the scenario's own plant,
    /// sensors and force commands) instead of taking the gains file's.
    #[serde(default)]
    pub tune_in_loop: Option<InLoopTuning>,
    /// Actuator force bound `|u| ≤ u_max`, N (the command is clamped to it; the P-only
    /// tuning trials stop when they reach it). Absent: the command message's range.
    #[serde(default)]
    pub force_limit_n: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct PidLoopFile {
    gains: PathBuf,
    #[serde(rename = "loop")]
    pid_loop: PidLoopConfig,
}

/// The gains file of a PID loop: parallel gains (seed 004) or the Ziegler–Nichols table
/// (seed 003).
#[derive(Debug, Clone, Copy)]
enum PidGains {
    Parallel(PidConfig),
    ZieglerNichols(ZieglerNicholsPidConfig),
}

/// A PID loop file read: its gains, loop and observer settings.
#[derive(Debug, Clone, Copy)]
pub struct PidLoop {
    gains: PidGains,
    /// The loop section.
    pub config: PidLoopConfig,
    observer: ObserverConfig,
}

impl PidLoop {
    /// Reads a PID loop file and the gains file it names (relative to it).
    ///
    /// # Errors
    /// Unreadable or malformed files.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let (file, observer): (PidLoopFile, ObserverConfig) = law_file(path)?;
        let gpath = path.parent().unwrap_or(Path::new(".")).join(&file.gains);
        let t = read_table(&gpath)?;
        let gains = if t.contains_key("ziegler_nichols") {
            PidGains::ZieglerNichols(typed(t, &gpath)?)
        } else {
            PidGains::Parallel(typed(t, &gpath)?)
        };
        if !(file.pid_loop.force_per_unit_n.is_finite() && file.pid_loop.force_per_unit_n > 0.0) {
            return Err(Error::Invalid {
                path: path.to_path_buf(),
                what: "loop.force_per_unit_n must be finite and > 0".into(),
            });
        }
        if file
            .pid_loop
            .force_limit_n
            .is_some_and(|f| !(f.is_finite() && f > 0.0))
        {
            return Err(Error::Invalid {
                path: path.to_path_buf(),
                what: "loop.force_limit_n must be finite and > 0".into(),
            });
        }
        Ok(Self {
            gains,
            config: file.pid_loop,
            observer,
        })
    }

    /// The Ziegler–Nichols critical point of this loop on `scenario` (P-only trials through
    /// the in-process runner: the scenario's plant, sensors and command quantisation, on a
    /// flat road with a setpoint step). `None` without `tune_in_loop`.
    ///
    /// # Errors
    /// The search's errors, or a scenario that cannot run.
    pub fn critical_point(&self, scenario: &Scenario) -> Result<Option<CriticalPoint>, Error> {
        let Some(t) = self.config.tune_in_loop else {
            return Ok(None);
        };
        let mut flat = scenario.clone();
        flat.road.profile = plant::road::Profile::Step(plant::road::Step {
            height_m: 0.0,
            start_s: 0.0,
            rise_s: 0.0,
        });
        flat.file.duration_s = t.horizon_s;
        let dt = 1.0 / flat.file.loop_rate_hz;
        let trial = |kp: f64| -> TrialRecord {
            let mut law = PidAdapter::p_only(self, &flat, kp, t.setpoint_step);
            let mut rec = TrialRecord {
                error: Vec::new(),
                escaped: false,
            };
            let Ok(mut runner) = plant::scenario::Runner::new(&flat, false) else {
                rec.escaped = true;
                return rec;
            };
            let mut frames = SensorFrames::default();
            while !runner.done() {
                runner.sense(&mut frames);
                let cmd = law.step(runner.time(), &frames, dt);
                let e = law.last_measurement - t.setpoint_step;
                rec.error.push(e);
                if !e.is_finite() || e.abs() > 10.0 * t.setpoint_step.abs() || law.at_limit {
                    rec.escaped = true;
                    break;
                }
                runner.apply(&cmd);
                runner.advance();
            }
            rec
        };
        let cp = find_critical_gain(trial, dt, &t.search).map_err(|e| Error::Config {
            path: scenario.path.clone(),
            source: e.into(),
        })?;
        Ok(Some(cp))
    }

    /// The PID configuration: the gains file's, or (with `tune_in_loop`) the ZN table applied
    /// to the critical point found on `scenario`'s loop, keeping the file's discrete settings.
    ///
    /// # Errors
    /// Invalid gains, or a failed search.
    pub fn pid_config(&self, scenario: &Scenario, path: &Path) -> Result<PidConfig, Error> {
        match self.gains {
            PidGains::Parallel(c) => Ok(c),
            PidGains::ZieglerNichols(mut z) => {
                if let Some(cp) = self.critical_point(scenario)? {
                    z.ziegler_nichols.kcr = cp.kcr;
                    z.ziegler_nichols.pcr_s = cp.pcr_s;
                }
                z.pid_config().map_err(|e| config_err(path, e))
            }
        }
    }
}

/// One PID per actuated corner (corner FL on quarter cars) on the same signal of each
/// corner, output a force.
#[derive(Debug)]
struct PidAdapter {
    pid: Pid,
    state: [PidState; 4],
    corners: usize,
    cfg: PidLoopConfig,
    obs: Observer,
    setpoint: f64,
    applied: [f64; 4],
    last_measurement: f64,
    at_limit: bool,
    name: String,
}

impl PidAdapter {
    fn new(pl: &PidLoop, pid: Pid, scenario: &Scenario, name: String) -> Option<Self> {
        Some(Self {
            state: [pid.new_state(); 4],
            corners: if is_quarter(&scenario.vehicle) { 1 } else { 4 },
            pid,
            cfg: pl.config,
            obs: Observer::new(&scenario.vehicle, pl.observer)?,
            setpoint: 0.0,
            applied: [0.0; 4],
            last_measurement: 0.0,
            at_limit: false,
            name,
        })
    }

    /// A P-only trial law (gain `kp` in the loop's units), setpoint `r`.
    fn p_only(pl: &PidLoop, scenario: &Scenario, kp: f64, r: f64) -> Self {
        let pid = Pid::new(PidConfig {
            kp: kp / pl.config.force_per_unit_n,
            ki: 0.0,
            kd: 0.0,
            derivative_filter_s: 0.0,
            output_min: f64::NEG_INFINITY,
            output_max: f64::INFINITY,
            anti_windup: controllers::pid::AntiWindup::None,
        })
        .expect("a finite non-negative gain");
        let mut a = Self::new(pl, pid, scenario, "P".into()).expect("quarter car");
        a.setpoint = r;
        a
    }
}

/// Largest force the command message carries, N (ACTUATOR_FORCE_CMD range).
pub(crate) fn force_cmd_limit() -> f64 {
    use chassis_can::Message;
    chassis_can::messages::ActuatorForceCmd::DEF.signals[2].max
}

impl ControlLaw for PidAdapter {
    fn name(&self) -> &str {
        &self.name
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let mut f = [0.0; 4];
        let lim = self
            .cfg
            .force_limit_n
            .map_or(force_cmd_limit(), |l| l.min(force_cmd_limit()));
        self.at_limit = false;
        // The half car's plant sums the two corner commands of an axle.
        let share = if self.obs.sums_axles() { 0.5 } else { 1.0 };
        self.obs.update(frames, &self.applied, dt);
        for (i, fi) in f.iter_mut().enumerate().take(self.corners) {
            let o = self.obs.outputs();
            let y = match self.cfg.measured {
                PidMeasured::Travel => o.deflection_m[i],
                PidMeasured::BodyToRoad => o.deflection_m[i] + o.tire_deflection_m[i],
                PidMeasured::Body => self.obs.corner_heave_m(i),
                PidMeasured::BodyAccel => o.heave_accel_mps2,
            };
            if i == 0 {
                self.last_measurement = y;
            }
            let out = self.pid.step(
                &mut self.state[i],
                &PidInput {
                    setpoint: self.setpoint,
                    measurement: y,
                },
                dt,
            );
            let u = out.output * self.cfg.force_per_unit_n * share;
            self.at_limit |= u.abs() >= lim;
            *fi = u.clamp(-lim, lim);
        }
        self.applied = f;
        Commands {
            force_n: f,
            ..Commands::default()
        }
    }
}

/// Skyhook / groundhook / hybrid on every corner from the observer's velocities.
#[derive(Debug)]
struct SkyhookAdapter {
    law: Skyhook,
    obs: Observer,
    applied: [f64; 4],
    name: &'static str,
}

impl ControlLaw for SkyhookAdapter {
    fn name(&self) -> &str {
        self.name
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let o = self.obs.update(frames, &self.applied, dt);
        let mut v = [CornerVelocities::default(); 4];
        for (i, c) in v.iter_mut().enumerate() {
            c.body_mps = o.body_corner_velocity_mps[i];
            c.wheel_mps = o.body_corner_velocity_mps[i] - o.deflection_rate_mps[i];
        }
        let out = self.law.step(&mut (), &v, dt);
        self.applied = out.map(|c| c.force_n);
        Commands {
            force_n: self.applied,
            ..Commands::default()
        }
    }
}

enum LqrKind {
    Quarter(Box<QuarterCarLqr>),
    Full(Box<FullCarLqr>, FullBodyParams),
}

struct LqrAdapter {
    law: LqrKind,
    obs: Observer,
    applied: [f64; 4],
}

impl ControlLaw for LqrAdapter {
    fn name(&self) -> &str {
        "LQR"
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let o = self.obs.update(frames, &self.applied, dt);
        self.applied = match &self.law {
            LqrKind::Quarter(l) => {
                let f = l.step(&mut (), &quarter_car_state(o), dt).force_n[0];
                [f, 0.0, 0.0, 0.0]
            }
            LqrKind::Full(l, body) => l.step(&mut (), &full_car_state(body, o), dt).force_n,
        };
        Commands {
            force_n: self.applied,
            ..Commands::default()
        }
    }
}

struct MpcAdapter {
    law: Box<Mpc>,
    state: Box<MpcState>,
    /// The MPC runs every `every` loop ticks (its model is sampled at that period); the
    /// force is held in between.
    every: usize,
    tick: usize,
    full: Option<FullBodyParams>,
    obs: Observer,
    applied: [f64; 4],
    setpoint: Vec<f64>,
}

impl ControlLaw for MpcAdapter {
    fn name(&self) -> &str {
        "MPC"
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let o = self.obs.update(frames, &self.applied, dt);
        let due = self.tick.is_multiple_of(self.every);
        self.tick += 1;
        if !due {
            return Commands {
                force_n: self.applied,
                ..Commands::default()
            };
        }
        let x: Vec<f64> = match &self.full {
            None => quarter_car_state(o).iter().copied().collect(),
            Some(body) => full_car_state(body, o).iter().copied().collect(),
        };
        let Some(input) = MpcInput::from_slices(&x, &self.setpoint) else {
            return Commands::default();
        };
        let out = self.law.step(&mut self.state, &input, dt);
        let mut f = [0.0; 4];
        for (k, u) in out.u.iter().enumerate().take(4) {
            f[k] = *u;
        }
        self.applied = f;
        Commands {
            force_n: f,
            ..Commands::default()
        }
    }
}

enum BsmcKind {
    Quarter(Box<Bsmc<1, 1>>, Box<BsmcState<1, 1>>),
    Half(Box<Bsmc<2, 2>>, Box<BsmcState<2, 2>>),
    Full(Box<Bsmc<3, 4>>, Box<BsmcState<3, 4>>),
}

struct BsmcAdapter {
    law: BsmcKind,
    obs: Observer,
    applied: [f64; 4],
}

impl ControlLaw for BsmcAdapter {
    fn name(&self) -> &str {
        "BSMC"
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        self.obs.update(frames, &self.applied, dt);
        let o = self.obs.outputs();
        // The observer knows when its tire-load estimate is a new sample.
        let fresh = Some(self.obs.tire_load_fresh());
        self.applied = match &mut self.law {
            BsmcKind::Quarter(l, s) => {
                let i = BsmcInput {
                    tire_load_fresh: fresh,
                    ..BsmcInput::quarter(o)
                };
                l.step(s, &i, dt).plant_forces_n()
            }
            BsmcKind::Half(l, s) => {
                let i = BsmcInput {
                    tire_load_fresh: fresh,
                    ..BsmcInput::half(o)
                };
                l.step(s, &i, dt).plant_forces_n()
            }
            BsmcKind::Full(l, s) => {
                let i = BsmcInput {
                    tire_load_fresh: fresh,
                    ..BsmcInput::full(o)
                };
                l.step(s, &i, dt).plant_forces_n()
            }
        };
        Commands {
            force_n: self.applied,
            ..Commands::default()
        }
    }
}

/// An MPC law file as the report reads it: the controllers' `MpcConfig` plus the adapter's
/// own top-level keys.
pub(crate) struct MpcLawFile {
    /// `sample_time_s`: the MPC's own period (a whole number of loop periods, at least one);
    /// Np steps of it are the prediction horizon. `None`: the loop period.
    pub sample_time_s: Option<f64>,
    /// `[observer]`: the bus-side observer's settings.
    pub observer: ObserverConfig,
    /// `extra_outputs`: tracked outputs added to the accelerations.
    pub extra_outputs: Vec<ExtraOutput>,
    /// The rest: the MPC itself.
    pub mpc: MpcConfig,
}

fn sample_time_err(path: &Path) -> Error {
    Error::Invalid {
        path: path.to_path_buf(),
        what: "sample_time_s must be a number >= the loop period".into(),
    }
}

impl MpcLawFile {
    pub(crate) fn load(path: &Path) -> Result<Self, Error> {
        let mut t = read_table(path)?;
        let sample_time_s = match t.remove("sample_time_s") {
            None => None,
            Some(toml::Value::Float(x)) if x.is_finite() => Some(x),
            Some(_) => return Err(sample_time_err(path)),
        };
        let observer = match t.remove("observer") {
            Some(toml::Value::Table(o)) => typed(o, path)?,
            _ => ObserverConfig::default(),
        };
        let extra_outputs = match t.remove("extra_outputs") {
            Some(v) => v.try_into().map_err(|source| Error::Parse {
                path: path.to_path_buf(),
                source,
            })?,
            None => Vec::new(),
        };
        Ok(Self {
            sample_time_s,
            observer,
            extra_outputs,
            mpc: typed(t, path)?,
        })
    }
}

/// Builds a suspension law for `scenario`'s vehicle from its configuration file.
///
/// Names ([`law_names`]): `passive` (no file); `pid` (a PID loop file `pid_seed00N_loop.toml`:
/// one PID per actuated corner); `skyhook`,
/// `groundhook`, `hybrid` (a skyhook file; the name only labels the law, the file's
/// `c_sky`/`c_ground`/`alpha` define it); `lqr` (quarter cars: `lqr_quarter_car*.toml`; full
/// car: `lqr_full_car.toml`); `mpc` (quarter cars: `mpc_seed002_*.toml`; full car:
/// `mpc_full_car*.toml`; an optional top-level `sample_time_s` sets the MPC's own period and
/// `extra_outputs` adds tracked outputs, see [`ExtraOutput`]); `bsmc` (seed 001's quarter,
/// half and full car). Laws designed on a model are designed for the scenario's loop period
/// (the MPC: for its own period).
///
/// # Errors
/// Unknown name, missing or invalid file, or a vehicle the law does not apply to.
pub fn build_law(
    name: &str,
    config: Option<&Path>,
    scenario: &Scenario,
) -> Result<Box<dyn ControlLaw>, Error> {
    let v = &scenario.vehicle;
    let vehicle_err = |why| Error::LawOnVehicle {
        law: name.to_string(),
        vehicle: v.name().to_string(),
        why,
    };
    if !law_names().contains(&name) {
        return Err(Error::UnknownLaw(name.to_string()));
    }
    if name == "passive" {
        return Ok(Box::new(Passive));
    }
    let path = config.ok_or_else(|| Error::MissingConfig(name.to_string()))?;
    let dt = 1.0 / scenario.file.loop_rate_hz;
    match name {
        "pid" => {
            let pl = PidLoop::load(path)?;
            let pid = Pid::new(pl.pid_config(scenario, path)?).map_err(|e| config_err(path, e))?;
            let label = match pl.gains {
                PidGains::Parallel(_) => "PID",
                PidGains::ZieglerNichols(_) => "PID (Ziegler-Nichols)",
            };
            Ok(Box::new(
                PidAdapter::new(&pl, pid, scenario, label.into())
                    .ok_or_else(|| vehicle_err("no suspension model"))?,
            ))
        }
        "skyhook" | "groundhook" | "hybrid" => {
            let (c, oc): (SkyhookConfig, _) = law_file(path)?;
            let law = Skyhook::new(c).map_err(|e| config_err(path, e))?;
            let obs = Observer::new(v, oc).ok_or_else(|| vehicle_err("no suspension model"))?;
            let label = match name {
                "skyhook" => "skyhook",
                "groundhook" => "groundhook",
                _ => "hybrid skyhook/groundhook",
            };
            Ok(Box::new(SkyhookAdapter {
                law,
                obs,
                applied: [0.0; 4],
                name: label,
            }))
        }
        "lqr" => {
            let (c, oc): (LqrConfig, _) = law_file(path)?;
            let obs = Observer::new(v, oc).ok_or_else(|| vehicle_err("no suspension model"))?;
            let law = match v {
                VehicleParams::FullNonlinear(p) => LqrKind::Full(
                    Box::new(FullCarLqr::full_car(c, p).map_err(|e| config_err(path, e))?),
                    p.body,
                ),
                _ => {
                    let car = design_quarter_car(v)
                        .ok_or_else(|| vehicle_err("LQR is designed for quarter and full cars"))?;
                    LqrKind::Quarter(Box::new(
                        QuarterCarLqr::quarter_car(c, &car).map_err(|e| config_err(path, e))?,
                    ))
                }
            };
            Ok(Box::new(LqrAdapter {
                law,
                obs,
                applied: [0.0; 4],
            }))
        }
        "mpc" => {
            let MpcLawFile {
                sample_time_s,
                observer: oc,
                extra_outputs: extra,
                mpc: c,
            } = MpcLawFile::load(path)?;
            let ts = match sample_time_s {
                None => dt,
                Some(x) if x >= dt => x,
                Some(_) => return Err(sample_time_err(path)),
            };
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let every = ((ts / dt).round() as usize).max(1);
            #[allow(clippy::cast_precision_loss)]
            let dt = every as f64 * dt;
            let obs = Observer::new(v, oc).ok_or_else(|| vehicle_err("no suspension model"))?;
            let (model, travel, full) = match v {
                VehicleParams::FullNonlinear(p) => {
                    let (m, t) = full_car_model(p, dt, &extra).map_err(|e| config_err(path, e))?;
                    (m, t, Some(p.body))
                }
                _ => {
                    let car = design_quarter_car(v)
                        .ok_or_else(|| vehicle_err("MPC is designed for quarter and full cars"))?;
                    let (m, t) =
                        quarter_car_model(&car, dt, &extra).map_err(|e| config_err(path, e))?;
                    (m, t, None)
                }
            };
            let ny = model.c.nrows();
            let law = Mpc::new(c, &model, Some(&travel)).map_err(|e| config_err(path, e))?;
            let state = Box::new(law.new_state());
            Ok(Box::new(MpcAdapter {
                law: Box::new(law),
                state,
                every,
                tick: 0,
                full,
                obs,
                applied: [0.0; 4],
                setpoint: vec![0.0; ny],
            }))
        }
        "bsmc" => {
            let (c, oc): (BsmcConfig, _) = law_file(path)?;
            let obs = Observer::new(v, oc).ok_or_else(|| vehicle_err("no suspension model"))?;
            let e = |x| config_err(path, x);
            let law = match v {
                VehicleParams::QuarterNonlinear(p) => {
                    let l = Bsmc::quarter(c, p).map_err(e)?;
                    let s = l.new_state();
                    BsmcKind::Quarter(Box::new(l), Box::new(s))
                }
                VehicleParams::HalfNonlinear(p) => {
                    let l = Bsmc::half(c, p).map_err(e)?;
                    let s = l.new_state();
                    BsmcKind::Half(Box::new(l), Box::new(s))
                }
                VehicleParams::FullNonlinear(p) => {
                    let l = Bsmc::full(c, p).map_err(e)?;
                    let s = l.new_state();
                    BsmcKind::Full(Box::new(l), Box::new(s))
                }
                _ => return Err(vehicle_err("BSMC needs one of seed 001's nonlinear cars")),
            };
            Ok(Box::new(BsmcAdapter {
                law,
                obs,
                applied: [0.0; 4],
            }))
        }
        _ => Err(Error::UnknownLaw(name.to_string())),
    }
}
