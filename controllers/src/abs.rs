//! ABS and air-spring levelling (seed 000, eqs 28–52):
//!
//! * [`slip`]: braking slip `S = 1 − ω·Rw/Ux` (seed 000's wheel model), guarded at low speed;
//! * [`AbsPid`]: PID slip control to the target slip 0.2 (seed 000: `Es = 0.2 − S`,
//!   `u = Kp·e + Ki·∫e + Kd·ė`), one loop per wheel, the pressure command never above the
//!   driver's demand and optionally rate-limited inside the loop (the anti-windup then knows
//!   the command that is sent), optionally shaped by the IT2 fuzzy braking track (seed 000
//!   Table 2b), optionally with the slip loop closed on the wheel-speed error (gain
//!   scheduling on speed) and the slip target scheduled on the identified surface
//!   ([`SlipSchedule`], with the reference speed bridged between its frames);
//! * [`RuleAbs`]: a rule-based (phase/threshold) baseline in the style of the classic Bosch
//!   cycle — pressure build, hold, release on slip and wheel-deceleration thresholds, on a
//!   low-passed wheel speed, with a memory of the pressure a release began at;
//! * [`Levelling`]: air-spring ride-height levelling with a hysteresis deadband → valve
//!   command in `[−1, 1]` per corner.
//!
//! Arrays are per wheel in the order FL, FR, RL, RR. Pressures in kPa, speeds in m/s and
//! rad/s, heights in m.

use serde::{Deserialize, Serialize};

use crate::fuzzy::{It2Fis, It2Input};
use crate::pid::{Pid, PidConfig, PidConfigError, PidInput, PidOutput, PidState};
use crate::{Controller, WHEELS, dt_ok, finite_nonneg, finite_pos};

/// Braking slip `S = 1 − ω·Rw/Ux` (0 free rolling, 1 locked, negative when driven).
///
/// Guard at low speed: the denominator is `max(Ux, min_speed_mps)`, so the estimate goes
/// smoothly to 0 as the car stops instead of dividing by zero; the result is clamped to
/// `[−1, 1]`. NaN inputs give 0.
#[must_use]
pub fn slip(
    wheel_speed_radps: f64,
    wheel_radius_m: f64,
    reference_speed_mps: f64,
    min_speed_mps: f64,
) -> f64 {
    let ux = reference_speed_mps.max(min_speed_mps);
    if ux.is_nan() || ux <= 0.0 {
        return 0.0;
    }
    let s = (reference_speed_mps - wheel_speed_radps * wheel_radius_m) / ux;
    if s.is_nan() { 0.0 } else { s.clamp(-1.0, 1.0) }
}

/// A first-order filtered differentiator, exact for a signal linear between samples
/// (same discretisation as the PID derivative): `v_k = a·v_{k−1} + (1 − a)·Δx/dt`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Differentiator {
    prev: f64,
    rate: f64,
    primed: bool,
}

impl Differentiator {
    fn update(&mut self, x: f64, dt: f64, tf: f64) -> f64 {
        if !self.primed {
            self.prev = x;
            self.rate = 0.0;
            self.primed = true;
        } else if dt_ok(dt) {
            let a = if tf > 0.0 { (-dt / tf).exp() } else { 0.0 };
            self.rate = a * self.rate + (1.0 - a) * (x - self.prev) / dt;
            self.prev = x;
        }
        self.rate
    }
}

/// The vehicle reference speed between its frames.
///
/// VEHICLE_REF comes every 10 ms, the loop runs every 2 ms: the loop sees each sample held
/// for several ticks, a staircase. Differentiated tick by tick that staircase reads as
/// deceleration spikes at every new frame, and the slip `S = 1 − ω·Rw/Ux` computed against
/// a held `Ux` saws by `|U̇x|·T/Ux` (0.5 % at 17 m/s, 3 % at 3 m/s on dry asphalt). A new
/// sample is a changed value (while braking the speed changes by far more than the signal's
/// resolution per frame); its rate is taken over the time since the previous sample and
/// low-pass filtered (time constant `tf`, exact for the sample interval), and between samples
/// the speed is extrapolated along that rate for at most `tf`. Without changes (steady speed,
/// standstill) the estimate is the held value.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ReferenceSpeed {
    last: f64,
    age: f64,
    rate: f64,
    primed: bool,
}

impl ReferenceSpeed {
    /// Returns the estimated speed and its filtered rate (m/s, m/s²).
    fn update(&mut self, ux: f64, dt: f64, tf: f64) -> (f64, f64) {
        let h = if dt_ok(dt) { dt } else { 0.0 };
        if !self.primed {
            *self = Self {
                last: ux,
                age: 0.0,
                rate: 0.0,
                primed: true,
            };
        } else if ux != self.last {
            let span = self.age + h;
            if span > 0.0 {
                let a = (-span / tf).exp();
                self.rate = a * self.rate + (1.0 - a) * (ux - self.last) / span;
            }
            self.last = ux;
            self.age = 0.0;
        } else {
            self.age += h;
        }
        let est = (self.last + self.rate * self.age.min(tf)).max(0.0);
        (est, self.rate)
    }
}

/// An ABS or levelling configuration error, naming the key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AbsConfigError {
    /// `wheel_radius_m`.
    #[error("abs.wheel_radius_m: must be finite and > 0 m")]
    WheelRadius,
    /// `min_speed_mps`.
    #[error("abs.min_speed_mps: must be finite and > 0 m/s")]
    MinSpeed,
    /// `slip_target`.
    #[error("abs.slip_target: must be in (0, 1)")]
    SlipTarget,
    /// `slip_target_min` / `slip_target_max`.
    #[error("abs.slip_target_min/slip_target_max: must satisfy 0 <= min <= slip_target <= max < 1")]
    SlipTargetRange,
    /// `slip_rate_filter_s` / `wheel_accel_filter_s`.
    #[error("abs.*_filter_s: must be finite and >= 0 s")]
    Filter,
    /// `fuzzy = true` but no braking fuzzy system was supplied.
    #[error("abs.fuzzy: true needs the braking system of the fuzzy supervisor configuration")]
    FuzzyMissing,
    /// The slip PID.
    #[error("abs.pid: {0}")]
    Pid(PidConfigError),
    /// `slip_schedule.decel_mps2` / `slip_schedule.slip`.
    #[error(
        "abs.slip_schedule: decel_mps2 must be finite and strictly increasing, slip finite and within [slip_target_min, slip_target_max]"
    )]
    SlipSchedule,
    /// `slip_schedule.decel_filter_s`.
    #[error("abs.slip_schedule.decel_filter_s: must be finite and > 0 s")]
    DecelFilter,
    /// `slip_schedule.rear_slip_scale`.
    #[error("abs.slip_schedule.rear_slip_scale: must be in (0, 2]")]
    RearSlipScale,
    /// `pressure_rate_kpa_per_s`.
    #[error("abs.pressure_rate_kpa_per_s: must be finite and >= 0 kPa/s (0: no rate limit)")]
    PressureRate,
    /// `slip_schedule.identify_slip`.
    #[error(
        "abs.slip_schedule.identify_slip: must be in (0, abs.slip_target]: above the target the wheels hold before identification, it is never reached"
    )]
    IdentifySlip,
    /// `decel_threshold_mps2`.
    #[error("abs.decel_threshold_mps2: must be finite and > 0 m/s^2")]
    DecelThreshold,
    /// `accel_threshold_mps2`.
    #[error("abs.accel_threshold_mps2: must be finite and > 0 m/s^2")]
    AccelThreshold,
    /// `accel_high_threshold_mps2`.
    #[error("abs.accel_high_threshold_mps2: must be finite and > accel_threshold_mps2")]
    AccelHighThreshold,
    /// `slip_threshold`.
    #[error("abs.slip_threshold: must be in (0, 1)")]
    SlipThreshold,
    /// `build_rate_kpa_per_s`.
    #[error("abs.build_rate_kpa_per_s: must be finite and > 0 kPa/s")]
    BuildRate,
    /// `slow_build_rate_kpa_per_s`.
    #[error("abs.slow_build_rate_kpa_per_s: must be finite, > 0 and <= build_rate_kpa_per_s")]
    SlowBuildRate,
    /// `release_rate_kpa_per_s`.
    #[error("abs.release_rate_kpa_per_s: must be finite and > 0 kPa/s")]
    ReleaseRate,
    /// `abs.deep_slip_threshold`.
    #[error("abs.deep_slip_threshold: must be in [slip_threshold, 1)")]
    DeepSlipThreshold,
    /// `abs.rebuild_fraction`.
    #[error("abs.rebuild_fraction: must be in [0, 1]")]
    RebuildFraction,
    /// `levelling.deadband_m` / `levelling.activation_band_m`.
    #[error(
        "levelling.deadband_m/activation_band_m: must satisfy 0 <= deadband_m <= activation_band_m, finite"
    )]
    Deadband,
    /// `levelling.gain_per_m`.
    #[error("levelling.gain_per_m: must be finite and > 0 (valve command per m)")]
    LevellingGain,
    /// `levelling.height_filter_s`.
    #[error("levelling.height_filter_s: must be finite and >= 0 s")]
    HeightFilter,
    /// `levelling.target_height_m`.
    #[error("levelling.target_height_m: must be finite")]
    TargetHeight,
    /// `levelling.standstill_speed_mps`.
    #[error("levelling.standstill_speed_mps: must be finite and >= 0 m/s")]
    StandstillSpeed,
    /// `levelling.standstill_settle_s`.
    #[error("levelling.standstill_settle_s: must be finite and >= 0 s")]
    StandstillSettle,
}

/// Input shared by both ABS controllers.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AbsInput {
    /// Wheel angular speed per wheel, rad/s.
    pub wheel_speed_radps: [f64; WHEELS],
    /// Vehicle reference speed (rig optical sensor or estimate), m/s.
    pub reference_speed_mps: f64,
    /// The driver's brake-pressure demand per wheel, kPa.
    pub driver_demand_kpa: [f64; WHEELS],
}

fn default_slip_target() -> f64 {
    0.2
}

fn one() -> f64 {
    1.0
}

/// What the slip PID regulates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlipError {
    /// Seed 000's slip error `e = S* − S` (unit slip). The gain from brake pressure to slip
    /// rate is `∝ 1/Ux` (`Ṡ ≈ Rw·(Tb − Fx·Rw)/(Jw·Ux)`), so a fixed-gain loop is sluggish at
    /// speed and nervous near standstill.
    #[default]
    Slip,
    /// The same error weighted by the reference speed, `e = (S* − S)·Ux` (m/s), which is the
    /// wheel circumferential-speed error `ω·Rw − (1 − S*)·Ux`: gain scheduling on speed that
    /// makes the loop gain independent of Ux (the wheel's torque balance has no Ux in it).
    WheelSpeed,
}

/// Slip target scheduled on the identified surface.
///
/// Seed 000 fixes the target at 0.2 and notes that the braking effort peaks between 15 and
/// 20 % skid (Figure 15); for its Magic Formula (eqs 29–33) with the Table 4 friction levels
/// the peak moves from ≈ 5 % slip on snow to ≈ 25 % on dry asphalt. The surface is
/// identified from the vehicle deceleration while the ABS regulates (the tires are then at
/// their friction limit, so `|U̇x| ≈ μ·g`): until a wheel regulates at `identify_slip`, the
/// target is `slip_target`; afterwards it is the piecewise-linear interpolation of `slip` over
/// `decel_mps2` (held constant outside), times `rear_slip_scale` on the rear axle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlipSchedule {
    /// Vehicle deceleration breakpoints, m/s², strictly increasing.
    pub decel_mps2: [f64; 4],
    /// Slip target at each breakpoint.
    pub slip: [f64; 4],
    /// Time constant of the filtered differentiator on the reference speed, s.
    pub decel_filter_s: f64,
    /// Factor on the scheduled target for the rear wheels. Braking moves load to the front
    /// axle, and the tire's peak slip falls with its load (for seed 000's Magic Formula about
    /// as `Fz^0.65`), so the unloaded rear peaks at a lower slip.
    #[serde(default = "one")]
    pub rear_slip_scale: f64,
    /// The surface counts as identified once a wheel's slip reaches this while its command
    /// is below the driver's demand (the PID holds the wheel back: it is at the tire's
    /// limit). It must be at or above the peak slip of the slipperiest surface, so the
    /// deceleration then reflects the road, and at most `slip_target`, which the wheels hold
    /// until the surface is identified; a lower value identifies during the pedal ramp,
    /// where the command lags the demand anyway, and the schedule then holds the target at
    /// the low deceleration of the ramp (a target that keeps the deceleration low).
    pub identify_slip: f64,
}

impl SlipSchedule {
    /// The scheduled target at a deceleration (before the rear-axle factor).
    #[must_use]
    pub fn target(&self, decel_mps2: f64) -> f64 {
        let (x, y) = (&self.decel_mps2, &self.slip);
        if decel_mps2.is_nan() || decel_mps2 <= x[0] {
            return y[0];
        }
        for k in 1..x.len() {
            if decel_mps2 <= x[k] {
                let f = (decel_mps2 - x[k - 1]) / (x[k] - x[k - 1]);
                return y[k - 1] + f * (y[k] - y[k - 1]);
            }
        }
        y[y.len() - 1]
    }
}

/// PID slip-control configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AbsPidConfig {
    /// Rolling radius `Rw`, m. Not written in the controller file: the caller sets it from
    /// the vehicle's `wheel.radius_m`, so it is typed once (0 until set, which `new` rejects).
    #[serde(default)]
    pub wheel_radius_m: f64,
    /// Below this reference speed the ABS is off and the driver's demand passes through.
    pub min_speed_mps: f64,
    /// Target slip (seed 000: 0.2).
    #[serde(default = "default_slip_target")]
    pub slip_target: f64,
    /// Lower clamp of the (fuzzy-shaped) slip target.
    pub slip_target_min: f64,
    /// Upper clamp of the (fuzzy-shaped) slip target.
    pub slip_target_max: f64,
    /// Time constant of the slip-rate filter, s (the rate feeds the fuzzy track).
    #[serde(default)]
    pub slip_rate_filter_s: f64,
    /// Use the fuzzy braking track: `target = slip_target − track(S − slip_target, Ṡ)`.
    #[serde(default)]
    pub fuzzy: bool,
    /// What the PID regulates (default: seed 000's slip error).
    #[serde(default)]
    pub error: SlipError,
    /// Slip target scheduled on the identified surface (default: the fixed `slip_target`).
    #[serde(default)]
    pub slip_schedule: Option<SlipSchedule>,
    /// Rate limit of the pressure command, kPa/s (0: none). The modulator command of a real
    /// loop goes through a rate limit (the daemon's safety gate slews it); a PID that does
    /// not know of it keeps integrating while the applied pressure lags, and the slip loop
    /// winds up into wheel lock. Here the limit is part of the law: each tick the PID's
    /// output window is `[p_prev − r·dt, p_prev + r·dt] ∩ [0, demand]`, so back-calculation
    /// tracks the command that is actually sent. Set it at or below the gate's slew limit.
    /// (Seed 000's modulator, eq 50, is the first-order lag `td` that follows the command;
    /// the rate limit is the command path's, which the seed does not model.)
    #[serde(default)]
    pub pressure_rate_kpa_per_s: f64,
    /// The slip PID: error `target − S` (unit slip), output the pressure command in kPa.
    /// Its output limits are intersected with `[0, driver demand]` each tick; use
    /// back-calculation anti-windup so a falling demand bleeds the integrator.
    pub pid: PidConfig,
}

/// Output of [`AbsPid`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AbsPidOutput {
    /// Brake-pressure command per wheel, kPa, in `[0, driver demand]`.
    pub pressure_kpa: [f64; WHEELS],
    /// Slip estimate per wheel.
    pub slip: [f64; WHEELS],
    /// Filtered slip rate per wheel, 1/s.
    pub slip_rate: [f64; WHEELS],
    /// Slip target used per wheel.
    pub slip_target: [f64; WHEELS],
    /// Fuzzy track (offset subtracted from the target) per wheel; 0 without fuzzy shaping.
    pub fuzzy_track: [f64; WHEELS],
    /// Filtered vehicle deceleration from the reference speed, m/s² (0 without a schedule).
    pub decel_mps2: f64,
    /// True once the surface is identified (a wheel has regulated) and the schedule applies.
    pub scheduled: bool,
    /// True where the slip loop is running (speed above the minimum and a demand present).
    pub active: [bool; WHEELS],
    /// PID terms per wheel (zero where inactive).
    pub pid: [PidOutput; WHEELS],
    /// True where the command rate limit bounded this tick's command.
    pub rate_limited: [bool; WHEELS],
}

/// State of [`AbsPid`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AbsPidState {
    pid: [PidState; WHEELS],
    /// Last pressure command per wheel, kPa (the start of this tick's rate window).
    command: [f64; WHEELS],
    slip_rate: [Differentiator; WHEELS],
    engaged: [bool; WHEELS],
    reference: ReferenceSpeed,
    identified: bool,
}

/// PID slip control per wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbsPid {
    config: AbsPidConfig,
    pid: Pid,
    fis: Option<It2Fis>,
}

impl AbsPid {
    /// Validates the configuration. `braking_fis` is the fuzzy braking track generator,
    /// used only when `config.fuzzy` is true (then it is required).
    ///
    /// # Errors
    /// The first parameter out of range; [`AbsConfigError::FuzzyMissing`] when
    /// `fuzzy = true` and no system is given.
    pub fn new(config: AbsPidConfig, braking_fis: Option<It2Fis>) -> Result<Self, AbsConfigError> {
        use AbsConfigError as E;
        if !finite_pos(config.wheel_radius_m) {
            return Err(E::WheelRadius);
        }
        if !finite_pos(config.min_speed_mps) {
            return Err(E::MinSpeed);
        }
        if !(config.slip_target > 0.0 && config.slip_target < 1.0) {
            return Err(E::SlipTarget);
        }
        if !(config.slip_target_min >= 0.0
            && config.slip_target_min <= config.slip_target
            && config.slip_target <= config.slip_target_max
            && config.slip_target_max < 1.0)
        {
            return Err(E::SlipTargetRange);
        }
        if !finite_nonneg(config.slip_rate_filter_s) {
            return Err(E::Filter);
        }
        if let Some(sc) = &config.slip_schedule {
            let increasing = sc.decel_mps2.windows(2).all(|p| p[0] < p[1])
                && sc.decel_mps2.iter().all(|x| x.is_finite());
            let in_range = sc.slip.iter().all(|y| {
                y.is_finite() && *y >= config.slip_target_min && *y <= config.slip_target_max
            });
            if !(increasing && in_range) {
                return Err(E::SlipSchedule);
            }
            if !finite_pos(sc.decel_filter_s) {
                return Err(E::DecelFilter);
            }
            if !(sc.rear_slip_scale > 0.0 && sc.rear_slip_scale <= 2.0) {
                return Err(E::RearSlipScale);
            }
            // Until identified the wheels regulate at `slip_target`; a higher threshold would
            // never be reached, and the schedule would silently never act.
            if !(sc.identify_slip > 0.0 && sc.identify_slip <= config.slip_target) {
                return Err(E::IdentifySlip);
            }
        }
        if !finite_nonneg(config.pressure_rate_kpa_per_s) {
            return Err(E::PressureRate);
        }
        let pid = Pid::new(config.pid).map_err(E::Pid)?;
        let fis = if config.fuzzy {
            Some(braking_fis.ok_or(E::FuzzyMissing)?)
        } else {
            None
        };
        Ok(Self { config, pid, fis })
    }
}

impl Controller for AbsPid {
    type Config = AbsPidConfig;
    type State = AbsPidState;
    type Input = AbsInput;
    type Output = AbsPidOutput;

    fn config(&self) -> &AbsPidConfig {
        &self.config
    }

    fn new_state(&self) -> AbsPidState {
        AbsPidState::default()
    }

    fn step(&self, state: &mut AbsPidState, input: &AbsInput, dt: f64) -> AbsPidOutput {
        let c = &self.config;
        let mut out = AbsPidOutput::default();
        let raw = input.reference_speed_mps;
        let mut ux = raw;
        // Surface identification: the deceleration of the reference speed, estimated per
        // frame (see `ReferenceSpeed`), which also bridges the speed between frames.
        let scheduled_base = c.slip_schedule.as_ref().map(|sc| {
            // A NaN speed is no frame: the estimate and its rate are held, not updated with a
            // made-up value (which would read as a sudden stop).
            let (est, rate) = if raw.is_nan() {
                (raw, state.reference.rate)
            } else {
                state.reference.update(raw, dt, sc.decel_filter_s)
            };
            if !raw.is_nan() {
                ux = est;
            }
            out.decel_mps2 = (-rate).max(0.0);
            (
                sc.target(out.decel_mps2),
                sc.rear_slip_scale,
                sc.identify_slip,
            )
        });
        let schedule_now = state.identified;
        out.scheduled = schedule_now && scheduled_base.is_some();
        // Speed weighting of the error (the wheel-speed error), never below the minimum speed.
        let weight = match c.error {
            SlipError::Slip => 1.0,
            SlipError::WheelSpeed => ux.max(c.min_speed_mps),
        };
        for w in 0..WHEELS {
            let s = slip(
                input.wheel_speed_radps[w],
                c.wheel_radius_m,
                ux,
                c.min_speed_mps,
            );
            let s_rate = state.slip_rate[w].update(s, dt, c.slip_rate_filter_s);
            let demand = if input.driver_demand_kpa[w].is_nan() {
                0.0
            } else {
                input.driver_demand_kpa[w].max(0.0)
            };
            out.slip[w] = s;
            out.slip_rate[w] = s_rate;
            let nominal = match scheduled_base {
                Some((base, rear, _)) if schedule_now => base * if w >= 2 { rear } else { 1.0 },
                _ => c.slip_target,
            };
            let track = self.fis.as_ref().map_or(0.0, |f| {
                f.evaluate(&It2Input {
                    value: s - nominal,
                    rate: s_rate,
                })
                .track
            });
            let target = (nominal - track).clamp(c.slip_target_min, c.slip_target_max);
            out.fuzzy_track[w] = track;
            out.slip_target[w] = target;
            // Below the minimum speed (or without NaN-free speed) the ABS is off.
            let fast_enough = ux >= c.min_speed_mps;
            if !fast_enough || demand <= 0.0 {
                out.pressure_kpa[w] = demand;
                state.command[w] = demand;
                if state.engaged[w] {
                    self.pid.reset(&mut state.pid[w]);
                    state.engaged[w] = false;
                }
                continue;
            }
            let pin = PidInput {
                setpoint: target * weight,
                measurement: s * weight,
            };
            if !state.engaged[w] {
                // Take over from the driver without a jump.
                self.pid.bumpless_start(&mut state.pid[w], &pin, demand);
                state.engaged[w] = true;
                state.command[w] = demand;
            }
            // The command's rate window (none without a rate limit); a demand below the
            // window wins, as the pressure never exceeds the driver's.
            let (lo, hi) = if c.pressure_rate_kpa_per_s > 0.0 {
                let step = if dt_ok(dt) {
                    c.pressure_rate_kpa_per_s * dt
                } else {
                    0.0
                };
                let prev = state.command[w];
                ((prev - step).max(0.0), (prev + step).min(demand))
            } else {
                (0.0, demand)
            };
            let po = self.pid.step_limited(&mut state.pid[w], &pin, dt, lo, hi);
            out.rate_limited[w] =
                po.saturated && ((po.output == hi && hi < demand) || (po.output == lo && lo > 0.0));
            out.pressure_kpa[w] = po.output;
            state.command[w] = po.output;
            out.active[w] = true;
            out.pid[w] = po;
            // The wheel regulates (its command is below the driver's demand with its slip at
            // or past the slipperiest surface's peak): the tires are at the friction limit
            // from now on, so the deceleration identifies the surface.
            if let Some((_, _, identify)) = scheduled_base
                && po.output < demand
                && s >= identify
            {
                state.identified = true;
            }
        }
        out
    }

    fn reset(&self, state: &mut AbsPidState) {
        *state = AbsPidState::default();
    }
}

// ----------------------------------------------------------------------------------------
// Rule-based ABS
// ----------------------------------------------------------------------------------------

/// Configuration of the rule-based ABS.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleAbsConfig {
    /// Rolling radius `Rw`, m. Not written in the controller file: the caller sets it from
    /// the vehicle's `wheel.radius_m`, so it is typed once (0 until set, which `new` rejects).
    #[serde(default)]
    pub wheel_radius_m: f64,
    /// Below this reference speed the ABS is off and the driver's demand passes through.
    pub min_speed_mps: f64,
    /// Wheel circumferential deceleration threshold `−a` (given as a positive number), m/s².
    pub decel_threshold_mps2: f64,
    /// Wheel re-acceleration threshold `+a`, m/s².
    pub accel_threshold_mps2: f64,
    /// High re-acceleration threshold `+A` (the surface got grippier), m/s².
    pub accel_high_threshold_mps2: f64,
    /// Slip threshold `λ1` that triggers a release.
    pub slip_threshold: f64,
    /// Deep-slip threshold `λ2 ≥ λ1`: in the hold after a release, a wheel above it that does
    /// not re-accelerate past `+a` is released further. Without it a wheel that slides into
    /// lock slower than `−a` (low μ, or a sensor that drops frames) stays held, locked.
    pub deep_slip_threshold: f64,
    /// Pressure build rate, kPa/s.
    pub build_rate_kpa_per_s: f64,
    /// Slow (stepped) re-build rate after a release, kPa/s.
    pub slow_build_rate_kpa_per_s: f64,
    /// Pressure release rate, kPa/s.
    pub release_rate_kpa_per_s: f64,
    /// Time constant of the wheel-acceleration filter, s.
    #[serde(default)]
    pub wheel_accel_filter_s: f64,
    /// Time constant of a first-order low-pass on the wheel circumferential speed `ω·Rw`
    /// before the slip and the acceleration are formed, s (0: unfiltered). The thresholds act
    /// on a derivative, which amplifies wheel-speed noise: 0.5 rad/s of white noise on 0.3 m
    /// wheels reads as ≈ 27 m/s² RMS of wheel acceleration behind a 5 ms acceleration filter
    /// alone (controllers/tests/abs.rs), against thresholds of 9–30 m/s², and the cycle keeps
    /// releasing. The two cascaded lags trade that noise for delay.
    #[serde(default)]
    pub wheel_speed_filter_s: f64,
    /// After a release the command re-builds at the build rate up to this fraction of the
    /// command at which the release began, then at the slow rate (0: slow rate from the
    /// start, the plain cycle). The classic cycle's memory of the lock pressure: the slow
    /// steps are spent only near the pressure that made the wheel unstable.
    #[serde(default)]
    pub rebuild_fraction: f64,
}

/// Phase of the rule-based cycle, per wheel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum AbsPhase {
    /// ABS off: the driver's demand passes through.
    #[default]
    Inactive,
    /// Pressure builds towards the driver's demand at the build rate.
    Build,
    /// Hold after the wheel deceleration crossed `−a`.
    Hold,
    /// Pressure release: slip above `λ1`, until the deceleration ends.
    Release,
    /// Hold while the wheel re-accelerates.
    HoldAfterRelease,
    /// Slow re-build towards the demand.
    SlowBuild,
}

/// Output of [`RuleAbs`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RuleAbsOutput {
    /// Brake-pressure command per wheel, kPa, in `[0, driver demand]`.
    pub pressure_kpa: [f64; WHEELS],
    /// Phase per wheel after this tick's transition.
    pub phase: [AbsPhase; WHEELS],
    /// Slip estimate per wheel.
    pub slip: [f64; WHEELS],
    /// Filtered wheel circumferential acceleration `Rw·ω̇` per wheel, m/s².
    pub wheel_accel_mps2: [f64; WHEELS],
}

/// State of [`RuleAbs`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RuleAbsState {
    phase: [AbsPhase; WHEELS],
    pressure: [f64; WHEELS],
    accel: [Differentiator; WHEELS],
    /// Low-passed wheel circumferential speed, m/s.
    speed: [f64; WHEELS],
    primed: [bool; WHEELS],
    /// Command when the last release began, kPa (0 before the first).
    release_from: [f64; WHEELS],
}

/// Rule-based (phase/threshold) ABS.
///
/// The industry baseline beside seed 000's slip control: the Bosch-style cycle on wheel
/// deceleration `−a`, re-acceleration `+a`/`+A` and slip `λ1` thresholds. Transitions per
/// wheel, with `a_w = Rw·ω̇`, `S` the slip, `p` the command, `p_r` the command when the last
/// release began and `f` the rebuild fraction:
///
/// | phase | pressure | to | when |
/// |---|---|---|---|
/// | Inactive | demand | Build | speed ≥ min and demand > 0 |
/// | Build | `min(p + build·dt, demand)` | Release / Hold | `S > λ1` / `a_w ≤ −a` |
/// | Hold | held | Release / SlowBuild | `S > λ1` / `a_w > −a` |
/// | Release | `max(p − release·dt, 0)` | HoldAfterRelease | `a_w > −a` |
/// | HoldAfterRelease | held | SlowBuild / Release / SlowBuild | `a_w ≥ +A` / (`a_w ≤ −a` and `S > λ1`) or (`S > λ2` and `a_w < +a`) / `a_w < +a` and `S ≤ λ1` |
/// | SlowBuild | up to `f·p_r` at the build rate, then `p + slow·dt`, at most demand | Release / Build | `a_w ≤ −a` or `S > λ1` / `p` reached demand |
///
/// Any phase goes to Inactive when the speed falls below the minimum or the demand is 0.
/// Transitions are evaluated on this tick's measurements first, then the new phase's
/// pressure law is applied. The pressure never exceeds the demand.
///
/// Two rules differ from the plain cycle, both measured on the seed 000 Table 4 stops
/// (`configs/controllers/abs_rule_based.toml`): a high re-acceleration `+A` re-builds fast
/// only up to `f·p_r`, not to the demand (at low speed on snow every recovery passed `+A`
/// and the fast build to the demand locked the wheels again each cycle); and a
/// wheel past `λ2` that does not re-accelerate is released further (a wheel sliding into lock
/// slower than `−a` otherwise stayed held, locked, for seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleAbs {
    config: RuleAbsConfig,
}

impl RuleAbs {
    /// Validates the configuration.
    ///
    /// # Errors
    /// The first parameter out of range.
    pub fn new(config: RuleAbsConfig) -> Result<Self, AbsConfigError> {
        use AbsConfigError as E;
        let c = &config;
        if !finite_pos(c.wheel_radius_m) {
            return Err(E::WheelRadius);
        }
        if !finite_pos(c.min_speed_mps) {
            return Err(E::MinSpeed);
        }
        if !finite_pos(c.decel_threshold_mps2) {
            return Err(E::DecelThreshold);
        }
        if !finite_pos(c.accel_threshold_mps2) {
            return Err(E::AccelThreshold);
        }
        if !(c.accel_high_threshold_mps2.is_finite()
            && c.accel_high_threshold_mps2 > c.accel_threshold_mps2)
        {
            return Err(E::AccelHighThreshold);
        }
        if !(c.slip_threshold > 0.0 && c.slip_threshold < 1.0) {
            return Err(E::SlipThreshold);
        }
        if !(c.deep_slip_threshold >= c.slip_threshold && c.deep_slip_threshold < 1.0) {
            return Err(E::DeepSlipThreshold);
        }
        if !finite_pos(c.build_rate_kpa_per_s) {
            return Err(E::BuildRate);
        }
        if !(finite_pos(c.slow_build_rate_kpa_per_s)
            && c.slow_build_rate_kpa_per_s <= c.build_rate_kpa_per_s)
        {
            return Err(E::SlowBuildRate);
        }
        if !finite_pos(c.release_rate_kpa_per_s) {
            return Err(E::ReleaseRate);
        }
        if !(finite_nonneg(c.wheel_accel_filter_s) && finite_nonneg(c.wheel_speed_filter_s)) {
            return Err(E::Filter);
        }
        if !(c.rebuild_fraction >= 0.0 && c.rebuild_fraction <= 1.0) {
            return Err(E::RebuildFraction);
        }
        Ok(Self { config })
    }

    fn transition(&self, phase: AbsPhase, s: f64, a_w: f64, p: f64, demand: f64) -> AbsPhase {
        let c = &self.config;
        let slip_high = s > c.slip_threshold;
        let decel = a_w <= -c.decel_threshold_mps2;
        match phase {
            AbsPhase::Inactive => AbsPhase::Build,
            AbsPhase::Build => {
                if slip_high {
                    AbsPhase::Release
                } else if decel {
                    AbsPhase::Hold
                } else {
                    AbsPhase::Build
                }
            }
            AbsPhase::Hold => {
                if slip_high {
                    AbsPhase::Release
                } else if !decel {
                    AbsPhase::SlowBuild
                } else {
                    AbsPhase::Hold
                }
            }
            AbsPhase::Release => {
                if decel {
                    AbsPhase::Release
                } else {
                    AbsPhase::HoldAfterRelease
                }
            }
            AbsPhase::HoldAfterRelease => {
                if a_w >= c.accel_high_threshold_mps2 {
                    AbsPhase::SlowBuild
                } else if (decel && slip_high)
                    || (s > c.deep_slip_threshold && a_w < c.accel_threshold_mps2)
                {
                    AbsPhase::Release
                } else if a_w < c.accel_threshold_mps2 && !slip_high {
                    AbsPhase::SlowBuild
                } else {
                    AbsPhase::HoldAfterRelease
                }
            }
            AbsPhase::SlowBuild => {
                if decel || slip_high {
                    AbsPhase::Release
                } else if p >= demand {
                    AbsPhase::Build
                } else {
                    AbsPhase::SlowBuild
                }
            }
        }
    }
}

impl Controller for RuleAbs {
    type Config = RuleAbsConfig;
    type State = RuleAbsState;
    type Input = AbsInput;
    type Output = RuleAbsOutput;

    fn config(&self) -> &RuleAbsConfig {
        &self.config
    }

    fn new_state(&self) -> RuleAbsState {
        RuleAbsState::default()
    }

    fn step(&self, state: &mut RuleAbsState, input: &AbsInput, dt: f64) -> RuleAbsOutput {
        let c = &self.config;
        let mut out = RuleAbsOutput::default();
        let ux = input.reference_speed_mps;
        let h = if dt_ok(dt) { dt } else { 0.0 };
        for w in 0..WHEELS {
            // Wheel circumferential speed, low-passed (exact first-order step; the first
            // sample initialises it, a non-finite sample is skipped).
            let v_raw = input.wheel_speed_radps[w] * c.wheel_radius_m;
            if v_raw.is_finite() {
                if !state.primed[w] || c.wheel_speed_filter_s <= 0.0 {
                    state.speed[w] = v_raw;
                    state.primed[w] = true;
                } else {
                    let k = 1.0 - (-h / c.wheel_speed_filter_s).exp();
                    state.speed[w] += k * (v_raw - state.speed[w]);
                }
            }
            let (s, a_w) = if state.primed[w] {
                let v_w = state.speed[w];
                (
                    slip(v_w, 1.0, ux, c.min_speed_mps),
                    state.accel[w].update(v_w, dt, c.wheel_accel_filter_s),
                )
            } else {
                (0.0, 0.0)
            };
            let demand = if input.driver_demand_kpa[w].is_nan() {
                0.0
            } else {
                input.driver_demand_kpa[w].max(0.0)
            };
            out.slip[w] = s;
            out.wheel_accel_mps2[w] = a_w;
            let p_prev = state.pressure[w];
            let fast_enough = ux >= c.min_speed_mps;
            let phase = if !fast_enough || demand <= 0.0 {
                AbsPhase::Inactive
            } else {
                self.transition(state.phase[w], s, a_w, p_prev, demand)
            };
            let p = match phase {
                AbsPhase::Inactive => {
                    state.release_from[w] = 0.0;
                    demand
                }
                AbsPhase::Build => {
                    if state.phase[w] == AbsPhase::Inactive {
                        // First tick of braking: the pressure the driver already asked for.
                        demand
                    } else {
                        p_prev + c.build_rate_kpa_per_s * h
                    }
                }
                AbsPhase::Hold | AbsPhase::HoldAfterRelease => p_prev,
                AbsPhase::Release => {
                    // p_r is the pressure at which the wheel first went unstable: a staged
                    // release (Release ⇄ HoldAfterRelease) keeps it.
                    if !matches!(
                        state.phase[w],
                        AbsPhase::Release | AbsPhase::HoldAfterRelease
                    ) {
                        state.release_from[w] = p_prev;
                    }
                    p_prev - c.release_rate_kpa_per_s * h
                }
                AbsPhase::SlowBuild => {
                    let fast_to = c.rebuild_fraction * state.release_from[w];
                    if p_prev < fast_to {
                        (p_prev + c.build_rate_kpa_per_s * h).min(fast_to)
                    } else {
                        p_prev + c.slow_build_rate_kpa_per_s * h
                    }
                }
            }
            .clamp(0.0, demand);
            state.phase[w] = phase;
            state.pressure[w] = p;
            out.phase[w] = phase;
            out.pressure_kpa[w] = p;
        }
        out
    }

    fn reset(&self, state: &mut RuleAbsState) {
        *state = RuleAbsState::default();
    }
}

// ----------------------------------------------------------------------------------------
// Air-spring levelling
// ----------------------------------------------------------------------------------------

/// Air-spring levelling configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevellingConfig {
    /// Target ride height per corner, m (FL, FR, RL, RR), in the ride-height sensor's frame.
    pub target_height_m: [f64; WHEELS],
    /// Inner deadband: an active corner stops when `|error| < deadband_m`.
    pub deadband_m: f64,
    /// Outer band: an idle corner starts when `|error| > activation_band_m`.
    pub activation_band_m: f64,
    /// Valve command per metre of error (saturates at ±1).
    pub gain_per_m: f64,
    /// Time constant of the ride-height low-pass filter, s (levelling must ignore ride
    /// motion; 0 = unfiltered).
    pub height_filter_s: f64,
    /// While the driver brakes, levelling holds (valves closed, filter restarted): the pitch
    /// of a stop is a transient load transfer, not a load change, and levelling it away
    /// leaves the car off its height when the pitch releases. Standing on the brake at or
    /// below this reference speed, m/s, the car levels again (loading at a standstill)...
    pub standstill_speed_mps: f64,
    /// ...once it has stood this long, s, for the stop's pitch to decay.
    pub standstill_settle_s: f64,
}

/// Input: measured ride height per corner, m, and whether the driver brakes at what speed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LevellingInput {
    /// Ride height per corner, m.
    pub ride_height_m: [f64; WHEELS],
    /// The driver brakes (pedal pressed).
    pub braking: bool,
    /// Reference (vehicle) speed, m/s; non-finite counts as moving.
    pub speed_mps: f64,
}

/// Output of [`Levelling`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LevellingOutput {
    /// Valve command per corner in `[−1, 1]`: +1 fill (raise), −1 exhaust (lower), 0 closed.
    pub valve_command: [f64; WHEELS],
    /// Filtered ride height, m.
    pub filtered_height_m: [f64; WHEELS],
    /// `target − filtered height`, m.
    pub error_m: [f64; WHEELS],
    /// True where the corner is levelling.
    pub active: [bool; WHEELS],
    /// Levelling holds because the driver brakes (moving, or not yet settled at a standstill).
    pub brake_hold: bool,
}

/// State of [`Levelling`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LevellingState {
    height: [f64; WHEELS],
    active: [bool; WHEELS],
    primed: bool,
    /// Time stood braking at or below the standstill speed, s.
    standstill_s: f64,
}

/// Ride height to target with hysteresis: `valve = clamp(gain·(target − h_f), −1, 1)` while
/// active, 0 while idle; `h_f` is the first-order filtered height (exact discretisation,
/// `h_f ← h_f + (1 − e^(−dt/T))·(h − h_f)`, the first sample initialises it). Held (valves
/// closed, the filter restarted) while the driver brakes, except standing at a standstill for
/// `standstill_settle_s` (air-suspension ECUs suspend levelling while braking for the reason
/// `standstill_speed_mps` gives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Levelling {
    config: LevellingConfig,
}

impl Levelling {
    /// Validates the configuration.
    ///
    /// # Errors
    /// The first parameter out of range.
    pub fn new(config: LevellingConfig) -> Result<Self, AbsConfigError> {
        use AbsConfigError as E;
        if !config.target_height_m.iter().all(|h| h.is_finite()) {
            return Err(E::TargetHeight);
        }
        if !(finite_nonneg(config.deadband_m)
            && config.activation_band_m.is_finite()
            && config.deadband_m <= config.activation_band_m)
        {
            return Err(E::Deadband);
        }
        if !finite_pos(config.gain_per_m) {
            return Err(E::LevellingGain);
        }
        if !finite_nonneg(config.height_filter_s) {
            return Err(E::HeightFilter);
        }
        if !finite_nonneg(config.standstill_speed_mps) {
            return Err(E::StandstillSpeed);
        }
        if !finite_nonneg(config.standstill_settle_s) {
            return Err(E::StandstillSettle);
        }
        Ok(Self { config })
    }
}

impl Controller for Levelling {
    type Config = LevellingConfig;
    type State = LevellingState;
    type Input = LevellingInput;
    type Output = LevellingOutput;

    fn config(&self) -> &LevellingConfig {
        &self.config
    }

    fn new_state(&self) -> LevellingState {
        LevellingState::default()
    }

    fn step(&self, state: &mut LevellingState, input: &LevellingInput, dt: f64) -> LevellingOutput {
        let c = &self.config;
        let mut out = LevellingOutput::default();
        // Brake hold (see `standstill_speed_mps`).
        let standing = input.speed_mps.abs() <= c.standstill_speed_mps;
        if input.braking && standing {
            if dt_ok(dt) {
                state.standstill_s += dt;
            }
        } else {
            state.standstill_s = 0.0;
        }
        if input.braking && (!standing || state.standstill_s < c.standstill_settle_s) {
            let standstill_s = state.standstill_s;
            *state = LevellingState {
                standstill_s,
                ..LevellingState::default()
            };
            out.brake_hold = true;
            return out;
        }
        let k = if !state.primed {
            1.0
        } else if dt_ok(dt) {
            if c.height_filter_s > 0.0 {
                1.0 - (-dt / c.height_filter_s).exp()
            } else {
                1.0
            }
        } else {
            0.0
        };
        let all_finite = input.ride_height_m.iter().all(|h| h.is_finite());
        for w in 0..WHEELS {
            if all_finite {
                state.height[w] += k * (input.ride_height_m[w] - state.height[w]);
            }
            let e = c.target_height_m[w] - state.height[w];
            if state.active[w] {
                if e.abs() < c.deadband_m {
                    state.active[w] = false;
                }
            } else if e.abs() > c.activation_band_m {
                state.active[w] = true;
            }
            out.valve_command[w] = if state.active[w] {
                (c.gain_per_m * e).clamp(-1.0, 1.0)
            } else {
                0.0
            };
            out.filtered_height_m[w] = state.height[w];
            out.error_m[w] = e;
            out.active[w] = state.active[w];
        }
        if all_finite {
            state.primed = true;
        }
        out
    }

    fn reset(&self, state: &mut LevellingState) {
        *state = LevellingState::default();
    }
}
