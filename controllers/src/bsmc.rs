//! Backstepping sliding-mode control (BSMC) of seed 001's nonlinear active suspension:
//! quarter, half and full car.
//!
//! # The law (seed 001; its equations were lost in extraction, this is the standard
//! structure its text describes)
//!
//! For each controlled body coordinate `q` (heave; pitch for the half and full car; roll for
//! the full car) with generalised inertia `m_q` (mass, pitch or roll inertia) and a reference
//! `q_ref(t)`:
//!
//! 1. tracking error `e1 = q − q_ref`;
//! 2. virtual control `α = q̇_ref − c1·e1` (the velocity that would make `ė1 = −c1·e1`);
//! 3. sliding variable `s = q̇ − α = ė1 + c1·e1`;
//! 4. commanded acceleration `v = α̇ − c2·s − η·sat(s/φ)`, `α̇ = q̈_ref − c1·ė1`,
//!    `sat(x) = clamp(x, −1, 1)` (a boundary layer of width `φ` replaces `sign(s)` to avoid
//!    chattering).
//!
//! If the body's generalised acceleration equals `v`, then `ṡ = −c2·s − η·sat(s/φ)`: outside
//! the layer `s` reaches it in finite time (`ṡ·sign(s) ≤ −η`), inside it `ṡ = −(c2 + η/φ)·s`;
//! and once `s ≈ 0`, `ė1 = −c1·e1`. The cascade of the two stable first-order systems is
//! stable (gains `c1, c2, η, φ > 0`; η and φ in the coordinate's units: m/s² and m/s for
//! heave, rad/s² and rad/s for pitch and roll). The gains are per unit inertia, so the same
//! numbers mean the same dynamics on any car.
//!
//! The body gets that acceleration when the actuators cancel the known spring and damper
//! forces and add the inertial term. With seed 001's corner model (`plant::models::quarter`,
//! Table 1): suspension force on the body `−(Fs + Fd)`, `Fs = k_l·d + k_nl·d³`,
//! `Fd = b_e·ḋ` extending (`ḋ > 0`) else `b_c·ḋ`, and actuator force `u` (positive pushing
//! body and wheel apart). The corner parameters are the plant's own
//! [`plant::params::NonlinearCornerParams`], read from the vehicle file.
//!
//! * **Quarter car**: `ms·z̈s = −Fs − Fd + u`, so `u = Fs + Fd + ms·v`.
//! * **Half car** (seed 001 Table 3; pitch θ positive nose down, front corner height
//!   `zc − a·θ`, rear `zc + b·θ`): `M·z̈c = Σ(u_i − Fs_i − Fd_i)`,
//!   `Iθ·θ̈ = −a·(u_f − F_f) + b·(u_r − F_r)`. With `T = [[1, 1], [−a, b]]` the axle forces
//!   solve `T·u = [M·v_z, Iθ·v_θ] + T·(Fs + Fd)` exactly (T is invertible).
//! * **Full car** (seed 001 Table 5, seed 000 eqs 1–8; roll φ positive left side up, corner
//!   heights `zg + p_i·θ + r_i·φ`, `p = [−L1, −L1, L2, L2]`, `r = [w, −w, w, −w]`): three laws
//!   (heave, pitch, roll) and four forces. `T = [1 1 1 1; p; r]` (3×4) has a one-dimensional
//!   null space, the warp pattern `[1, −1, −1, 1]` (whatever the geometry), so the forces are
//!   **allocated by the pseudo-inverse**: `u = T⁺·(G·v + T·(Fs + Fd))`, `T⁺ = Tᵀ(TTᵀ)⁻¹`,
//!   `G = diag(M, Iθ, Iφ)` — the smallest forces (in the 2-norm) that give the body the
//!   commanded heave, pitch and roll accelerations. The body sees exactly the same as with
//!   per-corner cancellation; the difference is that the warp part of the passive forces,
//!   which does not move the body, is left to act on the wheels (so the wheels' warp motion
//!   keeps its passive damping) instead of being cancelled at a cost in actuator force.
//!
//! Each force is then limited to `±u_max` (the vehicle's `limits.actuator_force_n`). On a
//! tick where a force saturates the body no longer follows `v` exactly; the output says so.
//! **Half car**: the seed's half car has one actuator per axle, so `u_max` limits the axle
//! force; the plant's half car sums its left and right corner inputs, so each corner command
//! is half the axle force ([`BsmcOutput::plant_forces_n`]).
//!
//! **Zero dynamics and tire-load feedback.** With the body's motion imposed, each wheel is
//! left on its tire, `mu·z̈u = ΔFz − F_i` with `F_i` the (small) force the body needs: the
//! passive damper that damped wheel hop is cancelled with everything else. With tire damping
//! (seed 001's quarter and half car) this zero dynamics is a damped oscillator, bounded as
//! seed 001 requires. Seed 001's full car has undamped tires (§1.1.2.3 and §4.1: "linear
//! springs without damping"), so its wheel hop is
//! undamped: on seed 001's bump the wheels lift off and land at several times the static
//! load (the tests measure it). The optional [`TireLoadFeedback`] (**an addition, not in the
//! seed**) adds `u_tire = −κp·ΔFz − κd·dΔFz/dt` to each corner (`ΔFz` the dynamic tire load,
//! its rate by a filtered backward difference): a virtual spring `κp·kt` and damper `κd·kt`
//! between wheel and road, which take part of the tire's load and damp the hop. The load may
//! come as a sample held over several ticks (an estimate refreshed with a wheel-acceleration
//! frame slower than the loop): the rate is then formed only between new samples, over the
//! time between them — a per-tick difference of a held signal is zero on the held ticks and
//! the whole change divided by one tick on the new one, a pulse train that `κd` turns into
//! force chatter. Which ticks bring a new sample the caller says
//! ([`BsmcInput::tire_load_fresh`], e.g. the observer that refreshes the estimate with a
//! frame); without it a value that changed counts as new. Without a new sample for a
//! configured time the rate falls to zero. A change is always divided by the time since the
//! last new sample, so a load whose sensor stalled and then resumes gives the mean rate over
//! the stall, never the whole change over the few ticks since the hold timed out. (Without
//! the caller's flag, a load that really stayed constant and starts moving again gets a small
//! rate for its first new sample, the exact one from the next: its repeated values cannot be
//! told from a stall.) Its reaction
//! on the body is not cancelled (the actuator cannot push the wheel without pushing the body):
//! the body law treats it as a disturbance, so `ṡ = −c2·s − η·sat(s/φ)` holds exactly only
//! without it. The output reports it separately.
//!
//! # Reference trajectory (documented choice)
//!
//! Seed 001 brings the body to rest along a polynomial in a chosen "reference time" `T`.
//! Here it is the quintic (minimum-jerk) polynomial from the state at planning time
//! `(q₀, q̇₀, q̈₀ = 0)` to rest `(0, 0, 0)` at `τ = T`, and zero afterwards:
//! `q_ref(τ) = q₀ + q̇₀·τ + c3·τ³ + c4·τ⁴ + c5·τ⁵`,
//! `c3 = −(10·q₀ + 6·q̇₀·T)/T³`, `c4 = (15·q₀ + 8·q̇₀·T)/T⁴`, `c5 = −(6·q₀ + 3·q̇₀·T)/T⁵`
//! (the general quintic with zero initial acceleration). It is planned on the first tick
//! after a reset, from the measured state, so `e1 = ė1 = s = 0` there: the controller takes
//! over without a force step, and a car engaged with the body displaced settles along the
//! polynomial instead of with the full gains. [`Bsmc::replan`] plans again from a given state
//! (e.g. when the supervisor re-engages). After `T` the law regulates the body to its static
//! position and rest.
//!
//! # Constraints (seed 001)
//!
//! Each tick reports the three constraints with their ratios (≤ 1 means satisfied):
//! actuator force `|u| ≤ u_max` (the applied force always is; the unlimited demand ratio
//! shows when the limit acts), suspension travel `|d| ≤ d_max` (`limits.suspension_travel_m`)
//! and dynamic tire load `|Ft + Fb| / F_static < 1` (the static load `(ms + mu)·g` for the
//! quarter car, the plant's own moment balance for the half and full car; the dynamic load is
//! a measured or estimated input).
//!
//! `step` does no allocation; a non-finite input gives zero force and says so (and the
//! tire-load rate restarts at 0 with the next valid input); a non-positive
//! or non-finite `dt` holds the reference clock and the tire-load rate filter.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use plant::models::{FL, FR, FullCar, HalfCar, Outputs, RL, RR};
use plant::params::{
    FullCarParams, HalfCarParams, LimitsParams, NonlinearCornerParams, ParamError,
    QuarterNonlinearParams,
};

use crate::{Controller, dt_ok, finite_pos};

/// Gains of one body coordinate's law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BsmcGains {
    /// Tracking-error gain `c1`, 1/s (> 0).
    pub c1: f64,
    /// Sliding-variable gain `c2`, 1/s (> 0).
    pub c2: f64,
    /// Switching gain `η`, m/s² (heave) or rad/s² (pitch, roll) (≥ 0).
    pub eta: f64,
    /// Boundary-layer width `φ`, m/s (heave) or rad/s (pitch, roll) (> 0).
    pub phi: f64,
}

/// Tire-load feedback: the zero-dynamics stabilisation described in the module
/// documentation (not in seed 001). Each actuator adds
/// `u_tire = −κp·ΔFz − κd·dΔFz/dt` with `ΔFz` its corner's dynamic tire load.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireLoadFeedback {
    /// `κp`, dimensionless (≥ 0): the share of the dynamic tire load the actuator takes over
    /// (with a tire of stiffness `kt`, a virtual spring `κp·kt` between wheel and road).
    pub load_gain: f64,
    /// `κd`, s (≥ 0): gain on the rate of the dynamic tire load (a virtual damper `κd·kt`
    /// between wheel and road).
    #[serde(default)]
    pub load_rate_gain_s: f64,
    /// Time constant of the first-order filter on that rate, s (≥ 0; 0: plain backward
    /// difference between new samples).
    #[serde(default)]
    pub rate_filter_s: f64,
    /// Longest time without a new sample (see [`BsmcInput::tire_load_fresh`]) before the held
    /// value counts as one, s (≥ 0): no change, so the rate falls to zero, and a sensor that
    /// stops does not keep the last rate; the next real change is still divided by the time
    /// since the last new sample. 0: every tick is a new sample (a load fresh on every tick,
    /// a repeated value a load that did not change).
    #[serde(default)]
    pub sample_hold_max_s: f64,
}

/// BSMC configuration: the reference time and one law per controlled body coordinate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BsmcConfig {
    /// Reference time `T` of the polynomial that brings the body to rest, s (> 0).
    pub reference_time_s: f64,
    /// Heave law (every car).
    pub heave: BsmcGains,
    /// Pitch law (half and full car only).
    #[serde(default)]
    pub pitch: Option<BsmcGains>,
    /// Roll law (full car only).
    #[serde(default)]
    pub roll: Option<BsmcGains>,
    /// Optional tire-load feedback (not in seed 001; absent: the seed's law alone).
    #[serde(default)]
    pub tire_load_feedback: Option<TireLoadFeedback>,
}

/// A body coordinate (names a law in errors and outputs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BsmcAxis {
    /// `heave`.
    Heave,
    /// `pitch`.
    Pitch,
    /// `roll`.
    Roll,
}

impl BsmcAxis {
    fn key(self) -> &'static str {
        match self {
            Self::Heave => "heave",
            Self::Pitch => "pitch",
            Self::Roll => "roll",
        }
    }
}

/// A BSMC configuration or vehicle error, naming the parameter.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum BsmcConfigError {
    /// `reference_time_s`.
    #[error("bsmc.reference_time_s: must be finite and > 0 s")]
    ReferenceTime,
    /// `<axis>.c1`.
    #[error("bsmc.{}.c1: must be finite and > 0", .0.key())]
    C1(BsmcAxis),
    /// `<axis>.c2`.
    #[error("bsmc.{}.c2: must be finite and > 0", .0.key())]
    C2(BsmcAxis),
    /// `<axis>.eta`.
    #[error("bsmc.{}.eta: must be finite and >= 0", .0.key())]
    Eta(BsmcAxis),
    /// `<axis>.phi`.
    #[error("bsmc.{}.phi: must be finite and > 0", .0.key())]
    Phi(BsmcAxis),
    /// A law this car needs is missing.
    #[error("bsmc.{}: required for this car", .0.key())]
    Missing(BsmcAxis),
    /// A law this car does not have is given.
    #[error("bsmc.{}: this car has no such coordinate", .0.key())]
    Unused(BsmcAxis),
    /// `tire_load_feedback.load_gain`.
    #[error("bsmc.tire_load_feedback.load_gain: must be finite and >= 0")]
    TireLoadGain,
    /// `tire_load_feedback.load_rate_gain_s`.
    #[error("bsmc.tire_load_feedback.load_rate_gain_s: must be finite and >= 0 s")]
    TireLoadRateGain,
    /// `tire_load_feedback.rate_filter_s`.
    #[error("bsmc.tire_load_feedback.rate_filter_s: must be finite and >= 0 s")]
    TireRateFilter,
    /// `tire_load_feedback.sample_hold_max_s`.
    #[error("bsmc.tire_load_feedback.sample_hold_max_s: must be finite and >= 0 s")]
    TireSampleHold,
    /// The vehicle parameters are invalid.
    #[error("bsmc vehicle: {0}")]
    Vehicle(ParamError),
}

impl BsmcGains {
    fn validate(&self, axis: BsmcAxis) -> Result<(), BsmcConfigError> {
        type E = BsmcConfigError;
        if !finite_pos(self.c1) {
            return Err(E::C1(axis));
        }
        if !finite_pos(self.c2) {
            return Err(E::C2(axis));
        }
        if !(self.eta.is_finite() && self.eta >= 0.0) {
            return Err(E::Eta(axis));
        }
        if !finite_pos(self.phi) {
            return Err(E::Phi(axis));
        }
        Ok(())
    }
}

/// The quintic reference of one coordinate (see the module documentation).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct QuinticReference {
    q0: f64,
    v0: f64,
    c3: f64,
    c4: f64,
    c5: f64,
    t_end: f64,
}

impl QuinticReference {
    /// From `(q0, v0, 0)` at τ = 0 to rest at `τ = t_end` (> 0).
    #[must_use]
    pub fn new(q0: f64, v0: f64, t_end: f64) -> Self {
        let t = t_end;
        Self {
            q0,
            v0,
            c3: -(10.0 * q0 + 6.0 * v0 * t) / (t * t * t),
            c4: (15.0 * q0 + 8.0 * v0 * t) / (t * t * t * t),
            c5: -(6.0 * q0 + 3.0 * v0 * t) / (t * t * t * t * t),
            t_end,
        }
    }

    /// `(q_ref, q̇_ref, q̈_ref)` at time `tau` since planning (zero after the end).
    #[must_use]
    pub fn eval(&self, tau: f64) -> (f64, f64, f64) {
        if tau.is_nan() || tau >= self.t_end {
            return (0.0, 0.0, 0.0);
        }
        let t = tau.max(0.0);
        let (c3, c4, c5) = (self.c3, self.c4, self.c5);
        let q = self.q0 + t * (self.v0 + t * t * (c3 + t * (c4 + t * c5)));
        let v = self.v0 + t * t * (3.0 * c3 + t * (4.0 * c4 + t * 5.0 * c5));
        let a = t * (6.0 * c3 + t * (12.0 * c4 + t * 20.0 * c5));
        (q, v, a)
    }
}

/// Measured quantities for one tick: `D` body coordinates, `C` actuated corners (axles for
/// the half car).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsmcInput<const D: usize, const C: usize> {
    /// Body coordinates: heave (m) [, pitch (rad) [, roll (rad)]].
    pub position: [f64; D],
    /// Their rates: m/s, rad/s.
    pub rate: [f64; D],
    /// Suspension deflection `d = zs − zu` per corner, m.
    pub deflection_m: [f64; C],
    /// Deflection rate `ḋ`, m/s.
    pub deflection_rate_mps: [f64; C],
    /// Dynamic tire load (total − static) per corner, N (for the constraint check only).
    pub dynamic_tire_load_n: [f64; C],
    /// Whether `dynamic_tire_load_n` is a new sample this tick, when the caller knows (its
    /// estimate is refreshed with a frame): the tire-load rate is then formed between new
    /// samples exactly. `None`: a value that changed counts as new (see the module docs).
    pub tire_load_fresh: Option<bool>,
}

impl<const D: usize, const C: usize> Default for BsmcInput<D, C> {
    fn default() -> Self {
        Self {
            position: [0.0; D],
            rate: [0.0; D],
            deflection_m: [0.0; C],
            deflection_rate_mps: [0.0; C],
            dynamic_tire_load_n: [0.0; C],
            tire_load_fresh: None,
        }
    }
}

impl BsmcInput<1, 1> {
    /// From the quarter car's sensor quantities (corner FL).
    #[must_use]
    pub fn quarter(o: &Outputs) -> Self {
        Self {
            position: [o.heave_m],
            rate: [o.heave_rate_mps],
            deflection_m: [o.deflection_m[FL]],
            deflection_rate_mps: [o.deflection_rate_mps[FL]],
            dynamic_tire_load_n: [o.tire_force_n[FL] - o.static_tire_force_n[FL]],
            tire_load_fresh: None,
        }
    }
}

impl BsmcInput<2, 2> {
    /// From the half car's sensor quantities (front axle from corner FL, rear from RL; the
    /// half car reports per-axle tire loads).
    #[must_use]
    pub fn half(o: &Outputs) -> Self {
        Self {
            position: [o.heave_m, o.pitch_rad],
            rate: [o.heave_rate_mps, o.pitch_rate_radps],
            deflection_m: [o.deflection_m[FL], o.deflection_m[RL]],
            deflection_rate_mps: [o.deflection_rate_mps[FL], o.deflection_rate_mps[RL]],
            dynamic_tire_load_n: [
                o.tire_force_n[FL] - o.static_tire_force_n[FL],
                o.tire_force_n[RL] - o.static_tire_force_n[RL],
            ],
            tire_load_fresh: None,
        }
    }
}

impl BsmcInput<3, 4> {
    /// From the full car's sensor quantities.
    #[must_use]
    pub fn full(o: &Outputs) -> Self {
        let mut dy = [0.0; 4];
        for (i, v) in dy.iter_mut().enumerate() {
            *v = o.tire_force_n[i] - o.static_tire_force_n[i];
        }
        Self {
            position: [o.heave_m, o.pitch_rad, o.roll_rad],
            rate: [o.heave_rate_mps, o.pitch_rate_radps, o.roll_rate_radps],
            deflection_m: o.deflection_m,
            deflection_rate_mps: o.deflection_rate_mps,
            dynamic_tire_load_n: dy,
            tire_load_fresh: None,
        }
    }
}

/// The terms of one coordinate's law on one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BsmcAxisTerms {
    /// `q_ref`.
    pub reference: f64,
    /// `q̇_ref`.
    pub reference_rate: f64,
    /// `q̈_ref`.
    pub reference_accel: f64,
    /// `e1 = q − q_ref`.
    pub e1: f64,
    /// Virtual control `α = q̇_ref − c1·e1`.
    pub alpha: f64,
    /// `α̇ = q̈_ref − c1·ė1`.
    pub alpha_rate: f64,
    /// Sliding variable `s = q̇ − α`.
    pub s: f64,
    /// Switching term `η·sat(s/φ)`.
    pub switching: f64,
    /// Commanded acceleration `v = α̇ − c2·s − η·sat(s/φ)`.
    pub accel_command: f64,
}

/// The three constraints of seed 001 on one tick, per corner (axle for the half car), as
/// ratios to their limits (≤ 1 satisfied; the tire ratio must stay < 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsmcConstraints<const C: usize> {
    /// Applied `|u| / u_max`.
    pub force_ratio: [f64; C],
    /// Unlimited demand `|u_unlimited| / u_max` (> 1: the limit acted).
    pub demand_ratio: [f64; C],
    /// `|d| / d_max`.
    pub travel_ratio: [f64; C],
    /// `|F_dynamic| / F_static` of the tire.
    pub tire_load_ratio: [f64; C],
    /// Every applied force within `u_max`.
    pub force_ok: bool,
    /// Every travel within `d_max`.
    pub travel_ok: bool,
    /// Every tire load ratio below 1.
    pub tire_ok: bool,
}

impl<const C: usize> Default for BsmcConstraints<C> {
    fn default() -> Self {
        Self {
            force_ratio: [0.0; C],
            demand_ratio: [0.0; C],
            travel_ratio: [0.0; C],
            tire_load_ratio: [0.0; C],
            force_ok: true,
            travel_ok: true,
            tire_ok: true,
        }
    }
}

impl<const C: usize> BsmcConstraints<C> {
    /// All three satisfied.
    #[must_use]
    pub fn all_ok(&self) -> bool {
        self.force_ok && self.travel_ok && self.tire_ok
    }
}

/// Output of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsmcOutput<const D: usize, const C: usize> {
    /// Each coordinate's law.
    pub axes: [BsmcAxisTerms; D],
    /// Spring + damper force `Fs + Fd` of each corner (what the control cancels), N.
    pub cancellation_n: [f64; C],
    /// Tire-load feedback term `−κp·ΔFz − κd·dΔFz/dt` of each corner (0 without it), N.
    pub tire_feedback_n: [f64; C],
    /// Force before the limit (BSMC force plus tire-load feedback), N.
    pub unsaturated_n: [f64; C],
    /// Force command, N (per axle for the half car).
    pub force_n: [f64; C],
    /// True if the limit changed any force.
    pub saturated: bool,
    /// The three constraints.
    pub constraints: BsmcConstraints<C>,
    /// The input had a non-finite value: zero force, terms zero.
    pub invalid_input: bool,
}

impl<const D: usize, const C: usize> Default for BsmcOutput<D, C> {
    fn default() -> Self {
        Self {
            axes: [BsmcAxisTerms::default(); D],
            cancellation_n: [0.0; C],
            tire_feedback_n: [0.0; C],
            unsaturated_n: [0.0; C],
            force_n: [0.0; C],
            saturated: false,
            constraints: BsmcConstraints::default(),
            invalid_input: false,
        }
    }
}

impl<const D: usize, const C: usize> BsmcOutput<D, C> {
    /// The command as the plant's four corner inputs `Input::force_n` (FL, FR, RL, RR):
    /// quarter car FL only; half car half of each axle force on each of its corners (the
    /// plant sums them); full car as is.
    #[must_use]
    pub fn plant_forces_n(&self) -> [f64; 4] {
        let mut f = [0.0; 4];
        match C {
            1 => f[FL] = self.force_n[0],
            2 => {
                f[FL] = 0.5 * self.force_n[0];
                f[FR] = 0.5 * self.force_n[0];
                f[RL] = 0.5 * self.force_n[1];
                f[RR] = 0.5 * self.force_n[1];
            }
            _ => f[..C.min(4)].copy_from_slice(&self.force_n[..C.min(4)]),
        }
        f
    }
}

/// Controller state: the reference plan and its clock, and the tire-load rate filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsmcState<const D: usize, const C: usize> {
    plan: [QuinticReference; D],
    tau_s: f64,
    planned: bool,
    prev_tire_load_n: [f64; C],
    tire_load_rate: [f64; C],
    /// Time since the rate filter last took a sample (a new value, or a held one timed out), s.
    tire_sample_age_s: f64,
    /// Time since the dynamic tire load last changed, s (with `sample_hold_max_s` 0, since
    /// the last tick: every tick is a sample).
    tire_change_age_s: f64,
    tire_initialized: bool,
}

impl<const D: usize, const C: usize> Default for BsmcState<D, C> {
    fn default() -> Self {
        Self {
            plan: [QuinticReference::default(); D],
            tau_s: 0.0,
            planned: false,
            prev_tire_load_n: [0.0; C],
            tire_load_rate: [0.0; C],
            tire_sample_age_s: 0.0,
            tire_change_age_s: 0.0,
            tire_initialized: false,
        }
    }
}

impl<const D: usize, const C: usize> BsmcState<D, C> {
    /// Time since the reference was planned, s.
    #[must_use]
    pub fn reference_clock_s(&self) -> f64 {
        self.tau_s
    }

    /// Whether a reference has been planned since the last reset.
    #[must_use]
    pub fn planned(&self) -> bool {
        self.planned
    }

    /// The reference plan of each coordinate.
    #[must_use]
    pub fn plan(&self) -> &[QuinticReference; D] {
        &self.plan
    }
}

/// A validated BSMC for `D` body coordinates and `C` actuated corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bsmc<const D: usize, const C: usize> {
    config: BsmcConfig,
    gains: [BsmcGains; D],
    /// Generalised inertias `G`.
    inertia: [f64; D],
    /// `T⁺` (C×D).
    alloc: [[f64; D]; C],
    /// `T⁺·T` (C×C; identity for the quarter and half car).
    project: [[f64; C]; C],
    corners: [NonlinearCornerParams; C],
    static_tire_n: [f64; C],
    limits: LimitsParams,
}

/// Quarter-car BSMC (heave; one actuator).
pub type QuarterBsmc = Bsmc<1, 1>;
/// Half-car BSMC (heave and pitch; one actuator per axle).
pub type HalfBsmc = Bsmc<2, 2>;
/// Full-car BSMC (heave, pitch, roll; four actuators).
pub type FullBsmc = Bsmc<3, 4>;

/// Spring + damper force of a seed-001 corner along +d (what the suspension exerts against
/// extension): `k_l·d + k_nl·d³ + (b_e if ḋ > 0 else b_c)·ḋ` (seed 001 Table 1).
#[inline]
#[must_use]
pub fn suspension_force(c: &NonlinearCornerParams, d: f64, dd: f64) -> f64 {
    let damping = if dd > 0.0 {
        c.damper_extension_ns_per_m
    } else {
        c.damper_compression_ns_per_m
    };
    c.spring_linear_n_per_m * d + c.spring_cubic_n_per_m3 * d * d * d + damping * dd
}

impl<const D: usize, const C: usize> Bsmc<D, C> {
    fn build(
        config: BsmcConfig,
        inertia: [f64; D],
        t: [[f64; C]; D],
        corners: [NonlinearCornerParams; C],
        static_tire_n: [f64; C],
        limits: LimitsParams,
    ) -> Result<Self, BsmcConfigError> {
        type E = BsmcConfigError;
        if !finite_pos(config.reference_time_s) {
            return Err(E::ReferenceTime);
        }
        let axes = [BsmcAxis::Heave, BsmcAxis::Pitch, BsmcAxis::Roll];
        let given = [Some(config.heave), config.pitch, config.roll];
        let mut gains = [config.heave; D];
        for (k, (axis, g)) in axes.iter().zip(given).enumerate() {
            match (k < D, g) {
                (true, Some(g)) => {
                    g.validate(*axis)?;
                    gains[k] = g;
                }
                (true, None) => return Err(E::Missing(*axis)),
                (false, Some(_)) => return Err(E::Unused(*axis)),
                (false, None) => {}
            }
        }
        if let Some(f) = config.tire_load_feedback {
            if !(f.load_gain.is_finite() && f.load_gain >= 0.0) {
                return Err(E::TireLoadGain);
            }
            if !(f.load_rate_gain_s.is_finite() && f.load_rate_gain_s >= 0.0) {
                return Err(E::TireLoadRateGain);
            }
            if !(f.rate_filter_s.is_finite() && f.rate_filter_s >= 0.0) {
                return Err(E::TireRateFilter);
            }
            if !(f.sample_hold_max_s.is_finite() && f.sample_hold_max_s >= 0.0) {
                return Err(E::TireSampleHold);
            }
        }
        // T⁺ = Tᵀ(TTᵀ)⁻¹ and T⁺T.
        let tm = DMatrix::from_fn(D, C, |i, j| t[i][j]);
        let ttt = &tm * tm.transpose();
        let inv = ttt
            .try_inverse()
            .ok_or(E::Vehicle(ParamError::Inconsistent {
                key: "body",
                reason: "the corner geometry does not span heave, pitch and roll",
            }))?;
        let pinv = tm.transpose() * inv;
        let proj = &pinv * &tm;
        let mut alloc = [[0.0; D]; C];
        let mut project = [[0.0; C]; C];
        for c in 0..C {
            for d in 0..D {
                alloc[c][d] = pinv[(c, d)];
            }
            for k in 0..C {
                project[c][k] = proj[(c, k)];
            }
        }
        Ok(Self {
            config,
            gains,
            inertia,
            alloc,
            project,
            corners,
            static_tire_n,
            limits,
        })
    }

    /// The force limit `u_max` per actuator, N.
    #[must_use]
    pub fn force_limit_n(&self) -> f64 {
        self.limits.actuator_force_n
    }

    /// The travel limit `d_max`, m.
    #[must_use]
    pub fn travel_limit_m(&self) -> f64 {
        self.limits.suspension_travel_m
    }

    /// Static tire load per corner (axle for the half car), N.
    #[must_use]
    pub fn static_tire_load_n(&self) -> [f64; C] {
        self.static_tire_n
    }

    /// The pseudo-inverse allocation `T⁺` (C×D), row per corner.
    #[must_use]
    pub fn allocation(&self) -> &[[f64; D]; C] {
        &self.alloc
    }

    /// The tire-load feedback term of each corner (updates the rate filter).
    fn tire_feedback(
        &self,
        state: &mut BsmcState<D, C>,
        input: &BsmcInput<D, C>,
        dt: f64,
        out: &mut [f64; C],
    ) {
        let Some(f) = self.config.tire_load_feedback else {
            return;
        };
        let load = &input.dynamic_tire_load_n;
        if !state.tire_initialized {
            state.prev_tire_load_n = *load;
            state.tire_load_rate = [0.0; C];
            state.tire_sample_age_s = 0.0;
            state.tire_change_age_s = 0.0;
            state.tire_initialized = true;
        } else if dt_ok(dt) {
            state.tire_sample_age_s += dt;
            state.tire_change_age_s += dt;
            // A load equal to the previous one is a held sample (the estimate is refreshed
            // with the wheel-acceleration frame, slower than the loop): the rate is formed
            // only between new samples, over the time between them, so a held sample gives
            // no zero-rate ticks and the new one no spike of the whole change over one tick.
            // Held for longer than `sample_hold_max_s`, the value counts as new (a zero
            // change, which the filter takes after the time since its last sample).
            // A new sample: as the caller says, or else a value that changed.
            let fresh = input
                .tire_load_fresh
                .unwrap_or(*load != state.prev_tire_load_n);
            let held = !fresh && state.tire_sample_age_s < f.sample_hold_max_s - 1e-12;
            if !held {
                let age = state.tire_sample_age_s;
                let a = if f.rate_filter_s > 0.0 {
                    (-age / f.rate_filter_s).exp()
                } else {
                    0.0
                };
                // A change is divided by the time since the last new sample, not since the
                // last time-out: after a stalled sensor resumes, the change since the stale
                // value took the whole stall, and over it the quotient is the load's mean rate
                // (never above its largest), where the time since the time-out (as little as
                // one tick) or the last sample interval would make a rate spike. Without a
                // stall the two times are the same. (Without `tire_load_fresh`, a load that
                // really stayed constant gets a small rate for its first change, the exact one
                // from the next: its repeated samples cannot be told from a stall.)
                let span = state.tire_change_age_s;
                for ((rate, now), prev) in state
                    .tire_load_rate
                    .iter_mut()
                    .zip(load)
                    .zip(&state.prev_tire_load_n)
                {
                    *rate = a * *rate + (1.0 - a) * (now - prev) / span;
                }
                state.prev_tire_load_n = *load;
                state.tire_sample_age_s = 0.0;
                if fresh || f.sample_hold_max_s == 0.0 {
                    state.tire_change_age_s = 0.0;
                }
            }
        }
        for c in 0..C {
            out[c] = -f.load_gain * load[c] - f.load_rate_gain_s * state.tire_load_rate[c];
        }
    }

    /// Plans the reference again from `position`/`rate` (see the module documentation) and
    /// restarts its clock.
    pub fn replan(&self, state: &mut BsmcState<D, C>, position: &[f64; D], rate: &[f64; D]) {
        for k in 0..D {
            state.plan[k] =
                QuinticReference::new(position[k], rate[k], self.config.reference_time_s);
        }
        state.tau_s = 0.0;
        state.planned = true;
    }
}

impl QuarterBsmc {
    /// BSMC for seed 001's nonlinear quarter car (Table 1).
    ///
    /// # Errors
    /// A gain out of range, a pitch or roll law given, or invalid vehicle parameters.
    pub fn quarter(
        config: BsmcConfig,
        params: &QuarterNonlinearParams,
    ) -> Result<Self, BsmcConfigError> {
        params.validate().map_err(BsmcConfigError::Vehicle)?;
        let static_n =
            (params.sprung_mass_kg + params.corner.unsprung_mass_kg) * params.gravity_mps2;
        Self::build(
            config,
            [params.sprung_mass_kg],
            [[1.0]],
            [params.corner],
            [static_n],
            params.limits,
        )
    }
}

impl HalfBsmc {
    /// BSMC for seed 001's nonlinear half car (Table 3): heave and pitch laws, front and rear
    /// axle forces.
    ///
    /// # Errors
    /// A gain out of range, a missing pitch law, a roll law given, or invalid vehicle
    /// parameters.
    pub fn half(config: BsmcConfig, params: &HalfCarParams) -> Result<Self, BsmcConfigError> {
        let car = HalfCar::new(params).map_err(BsmcConfigError::Vehicle)?;
        let b = &params.body;
        Self::build(
            config,
            [b.mass_kg, b.pitch_inertia_kgm2],
            [[1.0, 1.0], [-b.cg_to_front_m, b.cg_to_rear_m]],
            [params.front, params.rear],
            car.static_tire_load_n(),
            params.limits,
        )
    }
}

impl FullBsmc {
    /// BSMC for seed 001's nonlinear full car (Table 5): heave, pitch and roll laws,
    /// pseudo-inverse allocation to four corner forces.
    ///
    /// # Errors
    /// A gain out of range, a missing pitch or roll law, or invalid vehicle parameters.
    pub fn full(config: BsmcConfig, params: &FullCarParams) -> Result<Self, BsmcConfigError> {
        let car = FullCar::new(params).map_err(BsmcConfigError::Vehicle)?;
        let b = &params.body;
        let (l1, l2, w) = (b.cg_to_front_m, b.cg_to_rear_m, b.roll_arm_m);
        Self::build(
            config,
            [b.mass_kg, b.pitch_inertia_kgm2, b.roll_inertia_kgm2],
            [[1.0, 1.0, 1.0, 1.0], [-l1, -l1, l2, l2], [w, -w, w, -w]],
            [params.front, params.front, params.rear, params.rear],
            car.static_tire_load_n(),
            params.limits,
        )
    }
}

fn input_finite<const D: usize, const C: usize>(i: &BsmcInput<D, C>) -> bool {
    i.position
        .iter()
        .chain(&i.rate)
        .chain(&i.deflection_m)
        .chain(&i.deflection_rate_mps)
        .chain(&i.dynamic_tire_load_n)
        .all(|v| v.is_finite())
}

impl<const D: usize, const C: usize> Controller for Bsmc<D, C> {
    type Config = BsmcConfig;
    type State = BsmcState<D, C>;
    type Input = BsmcInput<D, C>;
    type Output = BsmcOutput<D, C>;

    fn config(&self) -> &BsmcConfig {
        &self.config
    }

    fn new_state(&self) -> BsmcState<D, C> {
        BsmcState::default()
    }

    // Per-coordinate and per-corner loops over several parallel fixed-size arrays.
    #[allow(clippy::needless_range_loop)]
    fn step(
        &self,
        state: &mut BsmcState<D, C>,
        input: &BsmcInput<D, C>,
        dt: f64,
    ) -> BsmcOutput<D, C> {
        let mut out = BsmcOutput::default();
        if !input_finite(input) {
            out.invalid_input = true;
            // The tire-load rate restarts (at 0) with the next valid input: the gap's time is
            // not counted, so a change across it must not be divided by the time before it.
            state.tire_initialized = false;
            return out;
        }
        if !state.planned {
            self.replan(state, &input.position, &input.rate);
        }
        // Generalised force wanted: G·v.
        let mut gen_force = [0.0; D];
        for k in 0..D {
            let g = &self.gains[k];
            let (r, rd, rdd) = state.plan[k].eval(state.tau_s);
            let e1 = input.position[k] - r;
            let de1 = input.rate[k] - rd;
            let alpha = rd - g.c1 * e1;
            let s = input.rate[k] - alpha;
            let alpha_rate = rdd - g.c1 * de1;
            let switching = g.eta * (s / g.phi).clamp(-1.0, 1.0);
            let v = alpha_rate - g.c2 * s - switching;
            out.axes[k] = BsmcAxisTerms {
                reference: r,
                reference_rate: rd,
                reference_accel: rdd,
                e1,
                alpha,
                alpha_rate,
                s,
                switching,
                accel_command: v,
            };
            gen_force[k] = self.inertia[k] * v;
        }
        for c in 0..C {
            out.cancellation_n[c] = suspension_force(
                &self.corners[c],
                input.deflection_m[c],
                input.deflection_rate_mps[c],
            );
        }
        self.tire_feedback(state, input, dt, &mut out.tire_feedback_n);
        let u_max = self.limits.actuator_force_n;
        let d_max = self.limits.suspension_travel_m;
        let mut cons = BsmcConstraints::default();
        for c in 0..C {
            let mut u = out.tire_feedback_n[c];
            for k in 0..D {
                u += self.alloc[c][k] * gen_force[k];
            }
            for j in 0..C {
                u += self.project[c][j] * out.cancellation_n[j];
            }
            let applied = u.clamp(-u_max, u_max);
            out.unsaturated_n[c] = u;
            out.force_n[c] = applied;
            out.saturated |= applied != u;
            cons.force_ratio[c] = applied.abs() / u_max;
            cons.demand_ratio[c] = u.abs() / u_max;
            cons.travel_ratio[c] = input.deflection_m[c].abs() / d_max;
            cons.tire_load_ratio[c] = input.dynamic_tire_load_n[c].abs() / self.static_tire_n[c];
            cons.force_ok &= cons.force_ratio[c] <= 1.0;
            cons.travel_ok &= cons.travel_ratio[c] <= 1.0;
            cons.tire_ok &= cons.tire_load_ratio[c] < 1.0;
        }
        out.constraints = cons;
        if dt_ok(dt) {
            state.tau_s += dt;
        }
        out
    }

    fn reset(&self, state: &mut BsmcState<D, C>) {
        *state = BsmcState::default();
    }
}
