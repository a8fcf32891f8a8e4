//! Adapters from `controllers` laws to [`plant::scenario::ControlLaw`].

use std::path::Path;

use chassis_can::messages::AnyMessage;
use controllers::Controller;
use controllers::abs::{
    AbsInput, AbsPid, AbsPidConfig, AbsPidOutput, AbsPidState, RuleAbs, RuleAbsConfig, RuleAbsState,
};
use controllers::fuzzy::{FuzzySupervisor, FuzzySupervisorConfig};
use plant::params::VehicleParams;
use plant::scenario::{Commands, ControlLaw, SensorFrames};

use crate::Error;

fn load<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    toml::from_str(&text).map_err(|source| Error::Parse {
        path: path.to_path_buf(),
        source,
    })
}

/// The wheel radius of a vehicle with wheels (the ABS configs take it from here, so it is
/// never typed twice).
fn wheel_radius(v: &VehicleParams) -> Result<f64, Error> {
    match v {
        VehicleParams::FullAirBraking(p) => Ok(p.wheel.radius_m),
        _ => Err(Error::VehicleLacks(
            "ABS needs a vehicle with wheel-spin dynamics (full_air_braking)",
        )),
    }
}

/// ABS input from the latest WHEEL_SPEED and VEHICLE_REF frames (None until both arrived).
fn abs_input(frames: &SensorFrames) -> Option<AbsInput> {
    let (Some(AnyMessage::WheelSpeed(w)), Some(AnyMessage::VehicleRef(r))) =
        (frames.latest[2], frames.latest[5])
    else {
        return None;
    };
    Some(AbsInput {
        wheel_speed_radps: [
            w.wheel_speed_fl,
            w.wheel_speed_fr,
            w.wheel_speed_rl,
            w.wheel_speed_rr,
        ],
        reference_speed_mps: r.ref_speed,
        driver_demand_kpa: [r.driver_brake_demand; 4],
    })
}

/// The ABS command as the bus carries it: ABS_CMD goes out on its DBC cycle time in whole
/// loop ticks (5 ms at a 2 ms loop: every second tick, as `chassisd` sends it), and the
/// actuator ECU applies the last frame until the next. The law still runs every tick (its
/// filters and integrators see every sample); only what reaches the modulator is held, so the
/// in-process loop is the loop the daemon closes.
#[derive(Debug, Clone, Copy, Default)]
struct BusHold {
    every: u64,
    tick: u64,
    held: Commands,
}

impl BusHold {
    /// Ticks between two ABS_CMD frames at loop period `dt`, by the DBC's schedule rule that
    /// the daemon sends its outputs with.
    fn ticks_per_frame(dt: f64) -> u64 {
        u64::from(chassis_can::busload::ticks_per_cycle(
            &chassis_can::messages::ABS_CMD,
            1.0 / dt,
        ))
    }

    /// The commands in force this tick: `fresh` on a frame tick, else the held ones.
    fn apply(&mut self, fresh: Commands, dt: f64) -> Commands {
        if self.every == 0 {
            self.every = Self::ticks_per_frame(dt);
        }
        if self.tick.is_multiple_of(self.every) {
            self.held = fresh;
        }
        self.tick += 1;
        self.held
    }
}

/// Seed 000's PID slip control, alone or "integrated" (on the IT2 fuzzy braking track).
#[derive(Debug)]
pub struct AbsPidLaw {
    law: AbsPid,
    state: AbsPidState,
    integrated: bool,
    last: AbsPidOutput,
    bus: BusHold,
}

impl AbsPidLaw {
    /// From a config file (`configs/controllers/abs_pid_*.toml`) and the vehicle; the slip
    /// target is the config's (seed 000's "ABS").
    ///
    /// # Errors
    /// Unreadable or invalid config, or a vehicle without wheels.
    pub fn new(config: &Path, vehicle: &VehicleParams) -> Result<Self, Error> {
        Self::build(config, None, vehicle)
    }

    /// Seed 000's "integrated ABS": the same PID, its slip target shaped by the braking
    /// system of the IT2 fuzzy supervisor (`fuzzy`, `configs/controllers/fuzzy_*.toml`;
    /// Table 2b) — `target = nominal − track(S − nominal, Ṡ)`.
    ///
    /// # Errors
    /// Unreadable or invalid configs, or a vehicle without wheels.
    pub fn integrated(config: &Path, fuzzy: &Path, vehicle: &VehicleParams) -> Result<Self, Error> {
        Self::build(config, Some(fuzzy), vehicle)
    }

    fn build(config: &Path, fuzzy: Option<&Path>, vehicle: &VehicleParams) -> Result<Self, Error> {
        let mut c: AbsPidConfig = load(config)?;
        c.wheel_radius_m = wheel_radius(vehicle)?;
        let fis = match fuzzy {
            Some(f) => {
                let fc: FuzzySupervisorConfig = load(f)?;
                c.fuzzy = true;
                Some(
                    FuzzySupervisor::new(fc)
                        .map_err(|e| Error::LawConfig(format!("{}: {e}", f.display())))?
                        .braking,
                )
            }
            None => None,
        };
        let law = AbsPid::new(c, fis)
            .map_err(|e| Error::LawConfig(format!("{}: {e}", config.display())))?;
        let state = law.new_state();
        Ok(Self {
            law,
            state,
            integrated: fuzzy.is_some(),
            last: AbsPidOutput::default(),
            bus: BusHold::default(),
        })
    }

    /// The law's output of the last tick (slip, targets, fuzzy track, PID terms).
    #[must_use]
    pub fn last_output(&self) -> &AbsPidOutput {
        &self.last
    }
}

impl ControlLaw for AbsPidLaw {
    fn name(&self) -> &str {
        if self.integrated {
            "integrated ABS (PID on the fuzzy slip track)"
        } else {
            "ABS (PID slip control)"
        }
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let fresh = abs_input(frames).map_or_else(Commands::default, |input| {
            let out = self.law.step(&mut self.state, &input, dt);
            self.last = out;
            Commands {
                abs_pressure_kpa: out.pressure_kpa,
                abs_modulating: out.active,
                ..Commands::default()
            }
        });
        self.bus.apply(fresh, dt)
    }
}

/// The rule-based (phase) ABS baseline.
#[derive(Debug)]
pub struct RuleAbsLaw {
    law: RuleAbs,
    state: RuleAbsState,
    bus: BusHold,
}

impl RuleAbsLaw {
    /// From a config file (`configs/controllers/abs_rule_based.toml`) and the vehicle.
    ///
    /// # Errors
    /// Unreadable or invalid config, or a vehicle without wheels.
    pub fn new(config: &Path, vehicle: &VehicleParams) -> Result<Self, Error> {
        let mut c: RuleAbsConfig = load(config)?;
        c.wheel_radius_m = wheel_radius(vehicle)?;
        let law =
            RuleAbs::new(c).map_err(|e| Error::LawConfig(format!("{}: {e}", config.display())))?;
        let state = law.new_state();
        Ok(Self {
            law,
            state,
            bus: BusHold::default(),
        })
    }
}

impl ControlLaw for RuleAbsLaw {
    fn name(&self) -> &str {
        "ABS (rule-based)"
    }
    fn step(&mut self, _t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let fresh = abs_input(frames).map_or_else(Commands::default, |input| {
            let out = self.law.step(&mut self.state, &input, dt);
            Commands {
                abs_pressure_kpa: out.pressure_kpa,
                abs_modulating: [true; 4],
                ..Commands::default()
            }
        });
        self.bus.apply(fresh, dt)
    }
}

/// Two laws on one car: the suspension actuators and air valves from one, the brakes from the
/// other (seed 000's configurations "suspension controller + ABS", which work side by side).
///
/// Per tick both laws see the same sensor frames; the commands are the suspension law's
/// `force_n` and `valve` with the brake law's `abs_pressure_kpa` and `abs_modulating`. The
/// plant runs its passive variant (no actuator force, valves closed) when the suspension law
/// is passive; the brakes act either way.
pub struct Composite {
    name: String,
    suspension: Box<dyn ControlLaw>,
    brakes: Box<dyn ControlLaw>,
}

impl std::fmt::Debug for Composite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Composite")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Composite {
    /// `suspension` drives forces and valves, `brakes` the ABS commands.
    #[must_use]
    pub fn new(suspension: Box<dyn ControlLaw>, brakes: Box<dyn ControlLaw>) -> Self {
        let name = format!("{} + {}", suspension.name(), brakes.name());
        Self {
            name,
            suspension,
            brakes,
        }
    }
}

impl ControlLaw for Composite {
    fn name(&self) -> &str {
        &self.name
    }
    fn is_passive(&self) -> bool {
        self.suspension.is_passive()
    }
    fn step(&mut self, t: f64, frames: &SensorFrames, dt: f64) -> Commands {
        let s = self.suspension.step(t, frames, dt);
        let b = self.brakes.step(t, frames, dt);
        Commands {
            force_n: s.force_n,
            valve: s.valve,
            abs_pressure_kpa: b.abs_pressure_kpa,
            abs_modulating: b.abs_modulating,
        }
    }
}
