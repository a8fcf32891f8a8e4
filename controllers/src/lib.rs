//! Control laws and the supervisor: no I/O, no clock, no allocation per step.
//!
//! Every controller has the same shape: an immutable, validated configuration (built by a
//! constructor that checks every parameter and names the offending key in its error) and a
//! separate, caller-owned state. One control tick is
//! [`Controller::step`]`(&self, &mut state, &input, dt) -> output`; [`Controller::reset`]
//! returns the state to its power-on value. `dt` is always explicit (seconds); nothing here
//! reads a clock, does I/O, or allocates inside `step` — the one documented exception is the
//! `clarabel` QP solve of the MPC on a tick where a constraint is active: its internal timers
//! read the clock and make one small allocation per solve (see [`mpc`]).
//!
//! Outputs are plain structs that expose their terms, so the daemon can log them per tick.
//!
//! | module | law | source |
//! |---|---|---|
//! | [`passive`] | zero actuator force | the baseline of every seed |
//! | [`pid`] | PID, anti-windup, filtered derivative on the measurement; Ziegler–Nichols table | seeds 003, 004 |
//! | [`skyhook`] | skyhook, groundhook, hybrid; active and clipped semi-active | textbook (Karnopp) |
//! | [`mpc`] | augmented Δu MPC (Wang), QP by `clarabel` | seed 002 |
//! | [`fuzzy`] | interval type-2 fuzzy supervisor, KM and EKM type reduction | seed 000 eqs 53–61, Table 2 |
//! | [`abs`] | slip estimate, PID slip control, rule-based ABS, air-spring levelling | seed 000 eqs 28–52 |
//! | [`lqr`] | discrete LQR with output weighting, DARE by doubling; quarter and full car | textbook (Anderson & Moore) |
//! | [`bsmc`] | backstepping sliding-mode control with a reference polynomial; quarter, half, full car | seed 001 |
//! | [`tuning`] | Ziegler–Nichols critical gain and period found by closed-loop simulation | seed 003 |
//!
//! Wheel-indexed arrays are always in the order FL, FR, RL, RR ([`Wheel`]). Pressures are in
//! kPa, forces in N, lengths in m, speeds in m/s and rad/s.

pub mod abs;
pub mod bsmc;
pub mod fuzzy;
pub mod lqr;
pub mod mpc;
pub mod nn;
pub mod passive;
pub mod pid;
pub mod skyhook;
pub mod tuning;

/// Number of wheels (and suspension corners) of the full car.
pub const WHEELS: usize = 4;

/// A wheel or suspension corner; the index order of every per-wheel array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wheel {
    /// Front left (index 0).
    FrontLeft = 0,
    /// Front right (index 1).
    FrontRight = 1,
    /// Rear left (index 2).
    RearLeft = 2,
    /// Rear right (index 3).
    RearRight = 3,
}

impl Wheel {
    /// All wheels in array order.
    pub const ALL: [Wheel; WHEELS] = [
        Wheel::FrontLeft,
        Wheel::FrontRight,
        Wheel::RearLeft,
        Wheel::RearRight,
    ];

    /// Index into a per-wheel array.
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// True for the front axle.
    #[must_use]
    pub const fn is_front(self) -> bool {
        matches!(self, Wheel::FrontLeft | Wheel::FrontRight)
    }
}

/// The common shape of every controller in this crate.
///
/// `Self` is the validated, immutable configuration; `State` is everything that changes from
/// tick to tick. `step` must not allocate, do I/O or read a clock.
pub trait Controller {
    /// The plain (serde) configuration this controller was built from.
    type Config;
    /// Mutable per-instance state (integrators, filters, previous samples, solver workspace).
    type State;
    /// One tick's input.
    type Input;
    /// One tick's output, with its terms exposed for logging.
    type Output;

    /// The configuration this controller was validated from.
    fn config(&self) -> &Self::Config;

    /// A fresh state, as after [`Controller::reset`]. May allocate (it runs once, at start).
    fn new_state(&self) -> Self::State;

    /// One control tick of length `dt` seconds. A non-finite or non-positive `dt` integrates
    /// nothing (filters and integrators hold) but still produces a valid output.
    fn step(&self, state: &mut Self::State, input: &Self::Input, dt: f64) -> Self::Output;

    /// Returns `state` to its power-on value without allocating.
    fn reset(&self, state: &mut Self::State);
}

/// A configuration error from any controller, naming the parameter at fault.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// PID configuration.
    #[error(transparent)]
    Pid(#[from] pid::PidConfigError),
    /// Ziegler–Nichols inputs.
    #[error(transparent)]
    ZieglerNichols(#[from] pid::ZieglerNicholsError),
    /// Skyhook / groundhook configuration.
    #[error(transparent)]
    Skyhook(#[from] skyhook::SkyhookConfigError),
    /// MPC configuration or model.
    #[error(transparent)]
    Mpc(#[from] mpc::MpcConfigError),
    /// Fuzzy supervisor configuration.
    #[error(transparent)]
    Fuzzy(#[from] fuzzy::FuzzyConfigError),
    /// ABS or levelling configuration.
    #[error(transparent)]
    Abs(#[from] abs::AbsConfigError),
    /// LQR configuration, model or design.
    #[error(transparent)]
    Lqr(#[from] lqr::LqrConfigError),
    /// BSMC configuration or vehicle.
    #[error(transparent)]
    Bsmc(#[from] bsmc::BsmcConfigError),
    /// Critical-gain search settings or outcome.
    #[error(transparent)]
    Tuning(#[from] tuning::TuningError),
    /// NN-predictive optimiser configuration.
    #[error(transparent)]
    Nnpc(#[from] nn::NnpcConfigError),
    /// NARX network weights.
    #[error(transparent)]
    Narx(#[from] nn::NarxError),
    /// Levenberg–Marquardt training settings or data.
    #[error(transparent)]
    Training(#[from] nn::LmError),
}

/// True if `dt` is usable for integration (finite and positive).
#[inline]
pub(crate) fn dt_ok(dt: f64) -> bool {
    dt.is_finite() && dt > 0.0
}

/// Checks a finite, non-negative number.
#[inline]
pub(crate) fn finite_nonneg(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

/// Checks a finite, strictly positive number.
#[inline]
pub(crate) fn finite_pos(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// Checks an output-limit pair: not NaN, `min < max` (infinite limits allowed).
#[inline]
pub(crate) fn limits_ok(min: f64, max: f64) -> bool {
    !min.is_nan() && !max.is_nan() && min < max && min != f64::INFINITY && max != f64::NEG_INFINITY
}
