//! The boundary between the daemon and the control laws.
//!
//! [`ControlInput`] is built from the mailbox every tick (signals plus per-message validity
//! plus the estimator's velocities); [`ControlOutput`] is what the laws want (forces per
//! corner, valve commands, ABS pressure and modulating flag per wheel) before the safety
//! gate. The laws themselves live in the `controllers` crate; this module only adapts them:
//! [`Suspension`] holds the configured law and its fallbacks, built once from the validated
//! configuration, and picks per tick the best law whose inputs are valid.

use chassis_can::messages::{
    ActuatorStatus, AirPressure, BodyImu, BrakePressure, HubAccel, RideHeight, SuspController,
    VehicleRef, WheelSpeed,
};
use controllers::Controller;
use controllers::abs::{
    AbsInput, AbsPid, AbsPidState, Levelling, LevellingInput, LevellingState, RuleAbs, RuleAbsState,
};
use controllers::passive::{Passive, PassiveConfig};
use controllers::pid::{Pid, PidInput, PidState};
use controllers::skyhook::{Skyhook, SkyhookConfig, SkyhookLawConfig};

use crate::config::{
    AbsConfig, AbsLawKind, SuspensionConfig, SuspensionLawKind, ValveConfig, ValveLawKind,
};
use crate::estimator::Estimate;

/// A signal group (one message's values) with its validity and reception time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sampled<M> {
    /// The latest accepted values (defaults until the first good frame).
    pub value: M,
    /// E2E validity (enough accepted frames, not timed out), and a value present.
    pub valid: bool,
    /// When the latest accepted frame was received, ns (0: never).
    pub rx_ns: u64,
}

/// Everything a law may use this tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlInput {
    /// Body IMU.
    pub imu: Sampled<BodyImu>,
    /// Ride heights (suspension deflections).
    pub ride: Sampled<RideHeight>,
    /// Wheel speeds.
    pub wheel: Sampled<WheelSpeed>,
    /// Hub accelerations.
    pub hub: Sampled<HubAccel>,
    /// Brake pressures.
    pub brake: Sampled<BrakePressure>,
    /// Reference speed and driver demand.
    pub vehicle: Sampled<VehicleRef>,
    /// Air pressures.
    pub air: Sampled<AirPressure>,
    /// Actuator ECU status.
    pub actuator: Sampled<ActuatorStatus>,
    /// Estimated corner velocities.
    pub estimate: Estimate,
}

/// What the laws ask for, before the safety gate. Arrays are FL, FR, RL, RR.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlOutput {
    /// Actuator force per corner, N (positive pushes body and wheel apart).
    pub force_n: [f64; 4],
    /// Air-spring valve per corner, −1 (exhaust) … +1 (fill), 0 closed.
    pub valve: [f64; 4],
    /// ABS pressure target per wheel, kPa.
    pub abs_pressure_kpa: [f64; 4],
    /// ABS modulating per wheel (false: driver pressure passes through).
    pub abs_modulating: [bool; 4],
}

impl ControlOutput {
    /// The safe command set: zero forces, valves closed, ABS pass-through.
    pub const SAFE: Self = Self {
        force_n: [0.0; 4],
        valve: [0.0; 4],
        abs_pressure_kpa: [0.0; 4],
        abs_modulating: [false; 4],
    };
}

/// The suspension laws available to the loop: the configured one and its fallbacks.
///
/// Immutable; the state lives in [`SuspensionState`]. The skyhook laws are stateless; the PID
/// keeps one state per corner, which restarts from rest whenever its input is lost and on
/// [`Suspension::reset`].
#[derive(Debug, Clone)]
pub struct Suspension {
    kind: SuspensionLawKind,
    passive: Passive,
    /// The configured skyhook law (may use wheel velocities).
    full: Option<Skyhook>,
    /// Needs wheel velocities (groundhook share, or a semi-active damper).
    full_needs_wheel: bool,
    /// Pure skyhook on the body velocity alone: the fallback when the ride height is lost.
    sky_only: Option<Skyhook>,
    full_label: SuspController,
    /// The PID law (`law = "pid"`), one loop per corner with the same gains.
    pid: Option<Pid>,
}

/// The suspension laws' per-corner state (the PID's integrators and derivative filters).
#[derive(Debug, Clone, Copy, Default)]
pub struct SuspensionState {
    pid: [PidState; 4],
}

fn sky_only(law: &SkyhookLawConfig) -> SkyhookLawConfig {
    SkyhookLawConfig {
        c_sky_ns_per_m: law.c_sky_ns_per_m,
        c_ground_ns_per_m: 0.0,
        alpha: 1.0,
        semi_active: None,
        force_limit_n: law.force_limit_n,
    }
}

fn needs_wheel(law: &SkyhookLawConfig) -> bool {
    law.semi_active.is_some() || (law.alpha < 1.0 && law.c_ground_ns_per_m > 0.0)
}

impl Suspension {
    /// Builds the laws from a validated configuration.
    ///
    /// # Errors
    /// The controllers crate rejects the parameters (cannot happen after
    /// [`crate::config::Config::load`], which runs the same check).
    pub fn new(cfg: &SuspensionConfig) -> Result<Self, controllers::ConfigError> {
        let passive = Passive::new(PassiveConfig {});
        let (full, sky, needs, label) = match (cfg.law, cfg.skyhook) {
            (SuspensionLawKind::Skyhook, Some(s)) => {
                let fallback = SkyhookConfig {
                    front: sky_only(&s.front),
                    rear: sky_only(&s.rear),
                };
                let label = if s.front.alpha == 0.0 && s.rear.alpha == 0.0 {
                    SuspController::Groundhook
                } else {
                    SuspController::Skyhook
                };
                (
                    Some(Skyhook::new(s)?),
                    Some(Skyhook::new(fallback)?),
                    needs_wheel(&s.front) || needs_wheel(&s.rear),
                    label,
                )
            }
            (SuspensionLawKind::Pid, _) => (None, None, false, SuspController::Pid),
            _ => (None, None, false, SuspController::Passive),
        };
        let pid = match (cfg.law, cfg.pid) {
            (SuspensionLawKind::Pid, Some(p)) => Some(Pid::new(p)?),
            _ => None,
        };
        Ok(Self {
            kind: cfg.law,
            passive,
            full,
            full_needs_wheel: needs,
            sky_only: sky,
            full_label: if cfg.law == SuspensionLawKind::Pid && pid.is_none() {
                SuspController::Passive
            } else {
                label
            },
            pid,
        })
    }

    /// A state at rest.
    #[must_use]
    pub fn new_state(&self) -> SuspensionState {
        SuspensionState::default()
    }

    /// Returns the stateful laws to rest (the PID's integrators and derivative filters), for
    /// a restart after the outputs were off.
    pub fn reset(&self, state: &mut SuspensionState) {
        *state = self.new_state();
    }

    /// The configured law's label.
    #[must_use]
    pub const fn configured(&self) -> SuspController {
        self.full_label
    }

    /// The best law whose inputs are valid: the configured one, then skyhook on the body
    /// velocity alone, then passive. Returns the forces and the law used.
    #[must_use]
    pub fn step(
        &self,
        state: &mut SuspensionState,
        input: &ControlInput,
        dt: f64,
    ) -> ([f64; 4], SuspController) {
        let est = &input.estimate;
        if let Some(pid) = &self.pid {
            if est.body_valid {
                // Seeds 003/004: PID on the sprung mass's motion with reference 0, force out
                // (u = Kp·e + Ki·∫e + Kd·ė, e = r − y). Here y is each corner's estimated body
                // velocity żs: Kp acts as a skyhook damper, Ki on the (leaky) body travel, Kd
                // on the body acceleration. Positive force pushes body and wheel apart, so a
                // rising body (żs > 0, e < 0) gets a negative force.
                let mut force = [0.0; 4];
                for ((f, s), c) in force.iter_mut().zip(&mut state.pid).zip(&est.corners) {
                    let i = PidInput {
                        setpoint: 0.0,
                        measurement: c.body_mps,
                    };
                    *f = pid.step(s, &i, dt).output;
                }
                return (force, SuspController::Pid);
            }
            // Input lost: passive now, and the PID starts from rest when it returns.
            self.reset(state);
        }
        if self.kind == SuspensionLawKind::Skyhook {
            if let Some(full) = &self.full
                && est.body_valid
                && (est.wheel_valid || !self.full_needs_wheel)
            {
                let out = full.step(&mut (), &est.corners, dt);
                return (out.map(|c| c.force_n), self.full_label);
            }
            if let Some(sky) = &self.sky_only
                && est.body_valid
            {
                let out = sky.step(&mut (), &est.corners, dt);
                return (out.map(|c| c.force_n), SuspController::Skyhook);
            }
        }
        (
            self.passive.step(&mut (), &(), dt).force_n,
            SuspController::Passive,
        )
    }
}

/// The ABS law: pass-through, or one of the `controllers` crate's laws. Immutable; the
/// state lives in [`AbsState`].
#[derive(Debug, Clone, Copy)]
// Built once and owned by the engine: the size difference costs nothing per tick.
#[allow(clippy::large_enum_variant)]
pub enum Abs {
    /// Driver pressure passes through; never modulating.
    PassThrough,
    /// Rule-based phase/threshold ABS.
    Rule(RuleAbs),
    /// PID slip control.
    Pid(AbsPid),
}

/// State of the ABS law.
#[derive(Debug, Clone, Copy)]
pub enum AbsState {
    /// No state.
    None,
    /// Rule-based.
    Rule(RuleAbsState),
    /// PID slip control.
    Pid(AbsPidState),
}

impl Abs {
    /// Builds the law from a validated configuration.
    ///
    /// # Errors
    /// The controllers crate rejects the parameters (not after `Config::load`).
    pub fn new(cfg: &AbsConfig) -> Result<Self, controllers::ConfigError> {
        Ok(match (cfg.law, cfg.rule, cfg.pid) {
            (AbsLawKind::RuleBased, Some(c), _) => Self::Rule(RuleAbs::new(c)?),
            (AbsLawKind::PidSlip, _, Some(c)) => Self::Pid(AbsPid::new(c, None)?),
            _ => Self::PassThrough,
        })
    }

    /// A fresh state (may allocate: called once, at start).
    #[must_use]
    pub fn new_state(&self) -> AbsState {
        match self {
            Self::PassThrough => AbsState::None,
            Self::Rule(l) => AbsState::Rule(l.new_state()),
            Self::Pid(l) => AbsState::Pid(l.new_state()),
        }
    }

    /// Pressure targets and modulating flags. Without valid wheel speeds and reference
    /// (speed and driver demand) the law is reset and the driver's pressure passes through.
    pub fn step(
        &self,
        state: &mut AbsState,
        input: &ControlInput,
        dt: f64,
    ) -> ([f64; 4], [bool; 4]) {
        let pass = ([0.0; 4], [false; 4]);
        let usable = input.wheel.valid && input.vehicle.valid;
        let w = &input.wheel.value;
        let a = AbsInput {
            wheel_speed_radps: [
                w.wheel_speed_fl,
                w.wheel_speed_fr,
                w.wheel_speed_rl,
                w.wheel_speed_rr,
            ],
            reference_speed_mps: input.vehicle.value.ref_speed,
            driver_demand_kpa: [input.vehicle.value.driver_brake_demand; 4],
        };
        match (self, state) {
            (Self::Rule(l), AbsState::Rule(s)) => {
                if !usable {
                    l.reset(s);
                    return pass;
                }
                let o = l.step(s, &a, dt);
                (
                    o.pressure_kpa,
                    o.phase.map(|p| p != controllers::abs::AbsPhase::Inactive),
                )
            }
            (Self::Pid(l), AbsState::Pid(s)) => {
                if !usable {
                    l.reset(s);
                    return pass;
                }
                let o = l.step(s, &a, dt);
                (o.pressure_kpa, o.active)
            }
            _ => pass,
        }
    }
}

/// The air-spring valve law: closed, or levelling from the `controllers` crate.
#[derive(Debug, Clone, Copy)]
pub enum Valves {
    /// Closed.
    Closed,
    /// Levelling.
    Levelling(Levelling),
}

impl Valves {
    /// Builds the law from a validated configuration.
    ///
    /// # Errors
    /// The controllers crate rejects the parameters (not after `Config::load`).
    pub fn new(cfg: &ValveConfig) -> Result<Self, controllers::ConfigError> {
        Ok(match (cfg.law, cfg.levelling) {
            (ValveLawKind::Levelling, Some(c)) => Self::Levelling(Levelling::new(c)?),
            _ => Self::Closed,
        })
    }

    /// A fresh state.
    #[must_use]
    pub fn new_state(&self) -> LevellingState {
        LevellingState::default()
    }

    /// Valve commands; closed (and the filter restarted) without valid ride heights and
    /// without a valid VEHICLE_REF (it cannot tell whether the driver brakes, nor at what
    /// speed). The law itself holds while the driver brakes, except after settling at a
    /// standstill (`controllers::abs::LevellingConfig::standstill_speed_mps`).
    pub fn step(&self, state: &mut LevellingState, input: &ControlInput, dt: f64) -> [f64; 4] {
        match self {
            Self::Closed => [0.0; 4],
            Self::Levelling(l) => {
                if !input.ride.valid || !input.vehicle.valid {
                    l.reset(state);
                    return [0.0; 4];
                }
                let r = &input.ride.value;
                let v = &input.vehicle.value;
                let i = LevellingInput {
                    ride_height_m: [
                        r.ride_height_fl,
                        r.ride_height_fr,
                        r.ride_height_rl,
                        r.ride_height_rr,
                    ],
                    braking: v.driver_brake_demand > 0.0,
                    speed_mps: v.ref_speed,
                };
                l.step(state, &i, dt).valve_command
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EstimatorConfig;
    use controllers::skyhook::{CornerVelocities, SemiActiveConfig};

    fn law(c_sky: f64, c_gnd: f64, alpha: f64, semi: bool) -> SkyhookLawConfig {
        SkyhookLawConfig {
            c_sky_ns_per_m: c_sky,
            c_ground_ns_per_m: c_gnd,
            alpha,
            semi_active: semi.then_some(SemiActiveConfig {
                c_min_ns_per_m: 100.0,
                c_max_ns_per_m: 5000.0,
            }),
            force_limit_n: 3000.0,
        }
    }

    fn suspension(l: SkyhookLawConfig) -> Suspension {
        Suspension::new(&SuspensionConfig {
            law: SuspensionLawKind::Skyhook,
            skyhook: Some(SkyhookConfig { front: l, rear: l }),
            pid: None,
            estimator: EstimatorConfig {
                heave_leak_hz: 0.3,
                deflection_rate_filter_hz: 40.0,
            },
        })
        .unwrap()
    }

    fn input(body: f64, wheel: f64, body_valid: bool, wheel_valid: bool) -> ControlInput {
        ControlInput {
            estimate: Estimate {
                corners: [CornerVelocities {
                    body_mps: body,
                    wheel_mps: wheel,
                }; 4],
                body_valid,
                wheel_valid,
            },
            ..ControlInput::default()
        }
    }

    #[test]
    fn configured_law_then_skyhook_on_the_body_then_passive() {
        let s = suspension(law(2000.0, 1000.0, 0.5, false));
        let mut st = s.new_state();
        // All valid: the hybrid law, 0.5·(−2000·0.1) + 0.5·(1000·(−0.2)) = −200 N.
        let (f, l) = s.step(&mut st, &input(0.1, -0.2, true, true), 0.002);
        assert_eq!(l, SuspController::Skyhook);
        assert!((f[0] + 200.0).abs() < 1e-9, "{f:?}");
        // No wheel velocity: pure skyhook on the body, −2000·0.1 = −200 N... with α = 1.
        let (f, l) = s.step(&mut st, &input(0.1, -0.2, true, false), 0.002);
        assert_eq!(l, SuspController::Skyhook);
        assert!((f[0] + 200.0).abs() < 1e-9);
        let (f, _) = s.step(&mut st, &input(0.2, 0.0, true, false), 0.002);
        assert!((f[3] + 400.0).abs() < 1e-9);
        // Nothing valid: passive.
        let (f, l) = s.step(&mut st, &input(0.1, -0.2, false, false), 0.002);
        assert_eq!(l, SuspController::Passive);
        assert_eq!(f, [0.0; 4]);
    }

    #[test]
    fn active_skyhook_without_ground_share_needs_no_wheel_velocity() {
        let s = suspension(law(3000.0, 0.0, 1.0, false));
        let mut st = s.new_state();
        let (f, l) = s.step(&mut st, &input(-0.1, 0.0, true, false), 0.002);
        assert_eq!(l, SuspController::Skyhook);
        assert!((f[0] - 300.0).abs() < 1e-9);
    }

    #[test]
    fn semi_active_needs_the_relative_velocity() {
        let s = suspension(law(3000.0, 0.0, 1.0, true));
        let mut st = s.new_state();
        // Body up 0.1, wheel at rest: rel 0.1, desired −300 dissipative: c = 3000 → −300 N.
        let (f, _) = s.step(&mut st, &input(0.1, 0.0, true, true), 0.002);
        assert!((f[0] + 300.0).abs() < 1e-9);
    }

    fn pid_law(kp: f64, ki: f64, max: f64) -> Suspension {
        Suspension::new(&SuspensionConfig {
            law: SuspensionLawKind::Pid,
            skyhook: None,
            pid: Some(controllers::pid::PidConfig {
                kp,
                ki,
                kd: 0.0,
                derivative_filter_s: 0.0,
                output_min: -max,
                output_max: max,
                anti_windup: controllers::pid::AntiWindup::Conditional,
            }),
            estimator: EstimatorConfig {
                heave_leak_hz: 0.3,
                deflection_rate_filter_hz: 40.0,
            },
        })
        .unwrap()
    }

    #[test]
    fn pid_opposes_the_body_velocity_and_integrates_it() {
        let s = pid_law(2000.0, 1000.0, 3000.0);
        let mut st = s.new_state();
        assert_eq!(s.configured(), SuspController::Pid);
        let dt = 0.001;
        // Tick 1: only the proportional part, −2000·0.1 = −200 N (the integral starts at 0).
        let (f, l) = s.step(&mut st, &input(0.1, 0.0, true, false), dt);
        assert_eq!(l, SuspController::Pid);
        assert!((f[0] + 200.0).abs() < 1e-9, "{f:?}");
        // Tick 2: plus Ki·e·dt of tick 1 = 1000·(−0.1)·0.001 = −0.1 N.
        let (f, _) = s.step(&mut st, &input(0.1, 0.0, true, false), dt);
        assert!((f[2] + 200.1).abs() < 1e-9, "{f:?}");
        // Per corner, each with its own state: the same input gives the same force.
        assert!(f.iter().all(|x| (x - f[0]).abs() < 1e-12));
    }

    #[test]
    fn pid_falls_back_to_passive_and_restarts_from_rest() {
        let s = pid_law(0.0, 1000.0, 3000.0);
        let mut st = s.new_state();
        let dt = 0.001;
        for _ in 0..10 {
            let _ = s.step(&mut st, &input(0.5, 0.0, true, false), dt);
        }
        // Ten ticks of Ki·e·dt = −0.5 N each: the next output is −5 N.
        let (f, _) = s.step(&mut st, &input(0.5, 0.0, true, false), dt);
        assert!((f[1] + 5.0).abs() < 1e-9, "{f:?}");
        // Body velocity lost: passive, and the integral is gone when it returns.
        let (f, l) = s.step(&mut st, &input(0.5, 0.0, false, false), dt);
        assert_eq!((f, l), ([0.0; 4], SuspController::Passive));
        let (f, l) = s.step(&mut st, &input(0.5, 0.0, true, false), dt);
        assert_eq!((f, l), ([0.0; 4], SuspController::Pid));
        // reset() does the same.
        let _ = s.step(&mut st, &input(0.5, 0.0, true, false), dt);
        s.reset(&mut st);
        let (f, _) = s.step(&mut st, &input(0.5, 0.0, true, false), dt);
        assert_eq!(f, [0.0; 4]);
    }

    #[test]
    fn pid_output_is_limited_and_does_not_wind_up() {
        let s = pid_law(1000.0, 100_000.0, 300.0);
        let mut st = s.new_state();
        let dt = 0.001;
        for _ in 0..1000 {
            let (f, _) = s.step(&mut st, &input(1.0, 0.0, true, false), dt);
            assert!(f.iter().all(|x| (-300.0..=300.0).contains(x)), "{f:?}");
        }
        // The integrator held while saturated: one tick of the opposite velocity leaves
        // saturation at once (a wound-up integral would keep it at −300 N).
        let (f, _) = s.step(&mut st, &input(-1.0, 0.0, true, false), dt);
        assert!(f[0] > -300.0, "{f:?}");
    }

    #[test]
    fn passive_law_is_always_zero() {
        let s = Suspension::new(&SuspensionConfig {
            law: SuspensionLawKind::Passive,
            skyhook: None,
            pid: None,
            estimator: EstimatorConfig {
                heave_leak_hz: 0.3,
                deflection_rate_filter_hz: 40.0,
            },
        })
        .unwrap();
        let mut st = s.new_state();
        let (f, l) = s.step(&mut st, &input(1.0, 1.0, true, true), 0.002);
        assert_eq!((f, l), ([0.0; 4], SuspController::Passive));
    }
}

#[cfg(test)]
mod valve_tests {
    use super::*;
    use controllers::abs::LevellingConfig;

    fn levelling() -> (Valves, LevellingConfig) {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/controllers/air_levelling.toml"
        );
        let c: LevellingConfig = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let v = Valves::new(&ValveConfig {
            law: ValveLawKind::Levelling,
            levelling: Some(c),
        })
        .unwrap();
        (v, c)
    }

    /// The car 20 mm low at every corner; VEHICLE_REF valid with `speed` and the pedal.
    fn low(speed_mps: f64, pedal_kpa: f64) -> ControlInput {
        let mut i = ControlInput::default();
        i.ride.valid = true;
        i.ride.value.ride_height_fl = -0.02;
        i.ride.value.ride_height_fr = -0.02;
        i.ride.value.ride_height_rl = -0.02;
        i.ride.value.ride_height_rr = -0.02;
        i.vehicle.valid = true;
        i.vehicle.value.ref_speed = speed_mps;
        i.vehicle.value.driver_brake_demand = pedal_kpa;
        i
    }

    #[test]
    fn levelling_reads_the_pedal_and_the_reference_speed_from_vehicle_ref() {
        let (v, c) = levelling();
        let dt = 0.01;
        let mut st = v.new_state();
        assert!(
            v.step(&mut st, &low(10.0, 0.0), dt)[0] > 0.0,
            "fills when low"
        );
        // Braking at speed: closed however long.
        for _ in 0..300 {
            assert_eq!(v.step(&mut st, &low(10.0, 2000.0), dt), [0.0; 4]);
        }
        // Standing on the brake: closed for the settling time, then filling.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let settle = (c.standstill_settle_s / dt).round() as usize;
        let opened = (0..settle + 10)
            .position(|_| v.step(&mut st, &low(0.0, 2000.0), dt)[0] > 0.0)
            .expect("levels at a standstill");
        assert!(opened + 1 >= settle, "opened after {opened} ticks");
        // Without a valid VEHICLE_REF: closed.
        let mut i = low(0.0, 0.0);
        i.vehicle.valid = false;
        assert_eq!(v.step(&mut st, &i, dt), [0.0; 4]);
    }
}
