//! Model predictive control in Liuping Wang's augmented Δu formulation (seed 002), for a
//! generic discrete LTI plant, with input, input-rate and linear output constraints solved as
//! a QP by `clarabel` each tick.
//!
//! # Formulation (seed 002; Wang, *Model Predictive Control System Design and Implementation
//! Using MATLAB*, ch. 1–2)
//!
//! Plant, discrete, one controller tick per sample: `xm(k+1) = Am·xm(k) + Bm·u(k)`,
//! `y(k) = Cm·xm(k) + Dm·u(k)`. Augmented state `x = [Δxm(k); y(k)]`,
//! `A = [Am 0; Cm·Am I]`, `B = [Bm; Cm·Bm]`, `C = [0 I]`. Over the prediction horizon `Np`
//! with `Nc` moves `ΔU = [Δu(k); …; Δu(k+Nc−1)]`: `Y = F·x + Φ·ΔU` with
//! `F = [CA; CA²; …; CA^Np]` and `Φ(i, j) = C·A^(i−1−j)·B` (zero for `j ≥ i`). The cost is
//! `J = (Rs − Y)ᵀ·Qy·(Rs − Y) + ΔUᵀ·Ru·ΔU` with `Rs` the setpoint repeated over the horizon,
//! `Qy = qy·I`, `Ru = ru·I`; the unconstrained minimiser is
//! `ΔU* = (ΦᵀQyΦ + Ru)⁻¹·ΦᵀQy·(Rs − F·x)`. Only the first move is applied (receding
//! horizon).
//!
//! **Direct feedthrough** (`Dm`, e.g. seed 002's body acceleration, which depends on the
//! actuator force at the same instant): the augmented `y` block tracks `Cm·xm` and the
//! feedthrough is added to each prediction, `y(k+i) = C·x(k+i) + Dm·u(k+i)` with
//! `u(k+i) = u(k−1) + Σ_{j ≤ min(i, Nc−1)} Δu(k+j)`. So `Y = F·x + Φ·ΔU + Γ·u(k−1)` where
//! `Φ(i, j)` gains `+Dm` for `j ≤ i` and `Γ` stacks `Dm`. With `Dm = 0` this is Wang's model
//! exactly.
//!
//! **Linear output constraints** `z = Cz·xm + Dz·u` (e.g. suspension travel `zs − zu`, a
//! state component): the augmented state is extended with `z(k) = Cz·xm(k)`, i.e.
//! `x = [Δxm; y; z]` with the `z` rows built like the `y` rows, so the predicted
//! `Z = G·x + H·ΔU + Γz·u(k−1)` is exact and `z_min ≤ Z ≤ z_max` becomes linear inequalities
//! on `ΔU`. They may be softened with one slack variable `ε ≥ 0` (all `z` bounds widened by
//! `ε`; the QP objective `½·J` gains `ρ·ε + ½·ρ·ε²`, an exact penalty for ρ large enough), so
//! a road the model cannot see never makes the QP infeasible.
//!
//! **Input constraints**: `u_min ≤ u(k−1) + Σ_{l ≤ j} Δu(k+l) ≤ u_max` for `j = 0..Nc−1`
//! and `du_min ≤ Δu(k+j) ≤ du_max`. Bounds may be `±inf` (that row is dropped).
//!
//! The model is sampled at the controller tick, so `step` does not use its `dt` argument: a
//! loop running at another rate needs a model discretised at that rate ([`discretize_zoh`]).
//! The road input of a suspension model is not an input here: it is an unmeasured
//! disturbance, which the Δu formulation's integral action rejects at steady state.
//!
//! # Scaling (documented choice)
//!
//! Weights act on **scaled** signals: `u_s = u / input_scale`, `y_s = y / output_scale`,
//! `z_s = z / constraint_scale` (per signal; default 1). Seed 002's `Ru = 0.02`, `Qy = 1`
//! only make sense this way: with the force in newtons the `Φ` entries are ~1e-3 (m/s² per
//! N) and `ΦᵀΦ` ~1e-6 is swamped by `Ru`; choose `input_scale` of the order of the actuator's
//! force range and `output_scale` of the order of the output's expected magnitude, so both
//! terms of `J` are O(1).
//!
//! # Solving, allocation and timing
//!
//! Everything that depends only on the model and the weights is computed at construction:
//! `F`, `Φ`, `Γ`, the Hessian `H = ΦᵀQyΦ + Ru`, the gain `K = H⁻¹ΦᵀQy`, the constraint matrix,
//! and the affine maps giving the constraint right-hand sides from `x` and `u(k−1)`. A tick
//! then costs a few matrix–vector products into preallocated workspaces in [`MpcState`]:
//!
//! 1. `e = Rs − F·x − Γ·u(k−1)`, `ΔU* = K·e` (unconstrained optimum);
//! 2. if `ΔU*` satisfies every constraint it is also the constrained optimum (the QP is
//!    convex) and is used directly — no solver call, no allocation;
//! 3. otherwise `q = −ΦᵀQy·e` and `b` are written into the `clarabel` solver owned by the
//!    state (`update_q`/`update_b`; `P` and `A` never change) and the QP is solved.
//!
//! # Constraint screening and polish (`solver.screening`, `solver.polish`; both off by default)
//!
//! Most rows of a large QP (the full car: 40 force rows, 80 travel rows) are inactive at the
//! optimum, yet each costs the interior-point method a row of its KKT system every iteration.
//! With **screening**, step 3 gives `clarabel` only a subset `S` of the rows: the QP is
//! convex, so the optimum of the QP restricted to `S` is the optimum of the full QP whenever
//! it satisfies the rows left out (it is feasible for the full QP and optimal for a
//! relaxation of it). `S` starts as a guess: the rows `ΔU*` violates and the previous
//! tick's active rows, or with the polish its guess below; after each solve every row left
//! out is checked on the result, the violated ones join `S`, and the QP is solved again
//! until none is (at most four rounds, then the full QP). The
//! reduced QPs are built once per state with fixed row capacities (4, 8, …, 32, 40, …):
//! every row slot dense over the decision vector, its values written per solve
//! (`update_A`), unused slots the row `0 ≤ 1`; a set larger than the largest capacity goes
//! to the full QP. They are posed in `v = Lᵀ·ΔU` with `H = L·Lᵀ` (precomputed):
//! `½ΔUᵀHΔU + qᵀΔU = ½vᵀv + (L⁻¹q)ᵀv`, `A·ΔU = (A·L⁻ᵀ)·v` — the same QP with an identity
//! Hessian, whose KKT factor over a few dense rows stays small — and are not equilibrated
//! (their rows change every solve; the signal scales make the data O(1)).
//!
//! The **polish** makes the answer exact rather than accurate to the interior-point
//! tolerance, and serves screening as a guess of the active set. From a set of working rows
//! taken as equalities it solves the optimality conditions in closed form (a Cholesky
//! factorisation of `Â·D⁻¹·Âᵀ`, `D` the Hessian in `v`), drops a row whose multiplier is
//! negative or adds the most violated row, and repeats (a primal–dual active-set step) until
//! every multiplier is `≥ 0` and every row of the **full** QP holds: those are the KKT
//! conditions of the full QP, so the point is its optimum to rounding. Started from the rows
//! the `clarabel` solution holds active (`z > s`), it replaces that solution. Started before
//! the first solve from the previous tick's active rows (none on a cold tick), its active
//! rows are the guess `S`: `clarabel` then solves the QP on just those rows, its result must
//! pass the re-check of every row like any other, and one solve usually suffices (always, on
//! the tests' random states and bump runs). A certified guess is already the full QP's
//! optimum: `clarabel` still solves (its answer is checked against every row and polished
//! like any other), but if it fails, the certified guess answers the tick
//! ([`MpcPath::Certified`]) instead of the full QP or the fallback. A polish that does not verify
//! (dependent rows, no settling within `2·n` steps) changes nothing: the tick keeps the
//! `clarabel` solution. [`MpcOutput`] reports the solves, the rows of the last one, and
//! whether the moves are polished.
//!
//! `clarabel` 0.11's `solve` is **not** allocation-free, and it reads the clock: its internal
//! timers (`Timers`, a map of named sub-timers, always on; no setting disables them) call
//! `std::time::Instant::now()` around every phase, and each `solve` re-creates the nested
//! sub-timer map of its "solve" timer that the previous solve's reset had dropped — measured
//! as exactly **one heap allocation (≈400 bytes) per solve**, in
//! `SubTimersMap::start_subtimer` (the map is dropped and rebuilt every solve, so memory use
//! does not grow). Everything else in the
//! tick (our workspaces, the `update_q`/`update_b` data updates, the KKT factorisation and
//! its buffers, the solution vectors) is preallocated. So: the unconstrained path and the
//! "unconstrained optimum is feasible" path allocate nothing and read no clock; a tick on
//! which a constraint is active makes that one allocation and a few clock reads inside
//! `clarabel` per solve (checked by the crate's allocation test; with screening, one solve
//! per screening round — the reduced QPs' `update_A`, the screening sets and the polish use
//! preallocated buffers). On a few full-car ticks a solve makes a second allocation inside
//! `clarabel`, with or without screening (measured on 200 random constrained states: 1 tick
//! of 198 with the full QP, 3 with screening and polish). If `clarabel` fails (numerical error,
//! iteration limit, infeasible hard constraints) the tick falls back to `ΔU*` clipped to the
//! input-rate and input bounds, and says so in [`MpcOutput::path`].

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use plant::models::full::{self as fullcar, FullCar, U_FORCE, Y_ACCEL, Y_DEFLECTION};
use plant::models::{Model, QuarterCar};
use plant::params::FullCarParams;

use crate::{Controller, finite_nonneg, finite_pos};

/// Largest plant state dimension an [`MpcInput`] can carry.
pub const MAX_STATES: usize = 32;
/// Largest number of plant inputs (the full car has 4 actuators).
pub const MAX_INPUTS: usize = 4;
/// Largest number of tracked outputs.
pub const MAX_OUTPUTS: usize = 8;
/// Largest prediction horizon accepted.
pub const MAX_HORIZON: usize = 500;

/// A discrete-time LTI plant, sampled at the controller tick:
/// `xm(k+1) = a·xm(k) + b·u(k)`, `y(k) = c·xm(k) + d·u(k)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LtiModel {
    /// `Am`, nx × nx.
    pub a: DMatrix<f64>,
    /// `Bm`, nx × nu.
    pub b: DMatrix<f64>,
    /// `Cm`, ny × nx.
    pub c: DMatrix<f64>,
    /// `Dm`, ny × nu (`None`: no feedthrough).
    pub d: Option<DMatrix<f64>>,
}

/// A linear function of the plant state and input to keep within bounds:
/// `z = c·xm + d·u` (e.g. suspension travel).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearOutput {
    /// `Cz`, nz × nx.
    pub c: DMatrix<f64>,
    /// `Dz`, nz × nu (`None`: zero).
    pub d: Option<DMatrix<f64>>,
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSolverConfig {
    /// Interior-point iteration limit per tick.
    #[serde(default = "default_max_iter")]
    pub max_iter: u32,
    /// Gap and feasibility tolerance (absolute and relative).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Use the unconstrained optimum without calling the solver when it is feasible.
    #[serde(default = "yes")]
    pub skip_solver_when_feasible: bool,
    /// Iterative refinement of each KKT solve (more accurate, slower).
    #[serde(default = "yes")]
    pub iterative_refinement: bool,
    /// Let the solver equilibrate (rescale) the QP at set-up. Turning it off can save
    /// iterations when the problem is already well scaled by the signal scales above.
    #[serde(default = "yes")]
    pub equilibrate: bool,
    /// Constraint screening: give `clarabel` only the rows that can be active (the rows the
    /// unconstrained optimum violates; with `polish`, the set the polish certifies from the
    /// previous tick's active rows), re-check every row on the result and add the violated
    /// ones until none is (the same optimum as the full QP; see the module documentation).
    /// Off: every row, every solve.
    #[serde(default)]
    pub screening: bool,
    /// Active-set polish: from a guess of the active rows (the interior-point solution's, or
    /// with `screening` first the previous tick's), solve the QP's optimality conditions
    /// exactly and keep that solution when it is verified optimal (every row satisfied, every
    /// multiplier ≥ 0); otherwise keep the solver's.
    #[serde(default)]
    pub polish: bool,
}

impl Default for MpcSolverConfig {
    fn default() -> Self {
        Self {
            max_iter: default_max_iter(),
            tolerance: default_tolerance(),
            skip_solver_when_feasible: true,
            iterative_refinement: true,
            equilibrate: true,
            screening: false,
            polish: false,
        }
    }
}

fn default_max_iter() -> u32 {
    50
}
fn default_tolerance() -> f64 {
    1e-8
}
fn yes() -> bool {
    true
}
fn default_np() -> usize {
    10
}
fn default_nc() -> usize {
    5
}
fn default_ru() -> f64 {
    0.02
}
fn default_qy() -> f64 {
    1.0
}

/// MPC configuration. Vectors left empty mean "1 for every signal" (scales) or "no bound"
/// (bounds); otherwise they must have one entry per input / output / constrained quantity.
/// Bounds are in physical units and may be `inf`/`-inf`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    /// Prediction horizon `Np` (default 10).
    #[serde(default = "default_np")]
    pub np: usize,
    /// Control horizon `Nc` (default 5), `1 ≤ Nc ≤ Np`.
    #[serde(default = "default_nc")]
    pub nc: usize,
    /// Input-rate weight `ru` (on scaled Δu), > 0 (default 0.02).
    #[serde(default = "default_ru")]
    pub ru: f64,
    /// Output weight `qy` (on scaled y), ≥ 0 (default 1).
    #[serde(default = "default_qy")]
    pub qy: f64,
    /// Physical units of one scaled input unit, per input (> 0).
    #[serde(default)]
    pub input_scale: Vec<f64>,
    /// Physical units of one scaled output unit, per output (> 0).
    #[serde(default)]
    pub output_scale: Vec<f64>,
    /// Physical units of one scaled constrained-quantity unit, per `z` (> 0).
    #[serde(default)]
    pub constraint_scale: Vec<f64>,
    /// Lower input bounds.
    #[serde(default)]
    pub u_min: Vec<f64>,
    /// Upper input bounds.
    #[serde(default)]
    pub u_max: Vec<f64>,
    /// Lower bounds on Δu per tick.
    #[serde(default)]
    pub du_min: Vec<f64>,
    /// Upper bounds on Δu per tick.
    #[serde(default)]
    pub du_max: Vec<f64>,
    /// Lower bounds on the constrained quantities `z`.
    #[serde(default)]
    pub z_min: Vec<f64>,
    /// Upper bounds on the constrained quantities `z`.
    #[serde(default)]
    pub z_max: Vec<f64>,
    /// Present: the `z` bounds are soft, with this slack weight `ρ` (> 0, on scaled `z`).
    #[serde(default)]
    pub soft_constraint_weight: Option<f64>,
    /// How the state increment `Δxm(k)` of the augmented state is formed.
    #[serde(default)]
    pub increment: StateIncrement,
    /// QP solver settings.
    #[serde(default)]
    pub solver: MpcSolverConfig,
}

/// How [`Mpc`] forms the state increment `Δxm(k)` of Wang's augmented state (`Model` is an
/// addition, not in seed 002 or Wang's text).
///
/// The prediction `Δxm(k+1) = Am·Δxm(k) + Bm·Δu(k)` is exact when the plant followed the model
/// from `k−1` to `k`. A disturbance that moves the state between two ticks (a road step
/// changing the tire deflection) puts its jump into the measured increment, and the model then
/// carries it forward as if it repeated every tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateIncrement {
    /// Wang's form: `Δxm(k) = xm(k) − xm(k−1)`, both measured.
    #[default]
    Measured,
    /// Against the state the model would have come from: `Δxm(k) = xm(k) − x̄(k−1)` with
    /// `Am·x̄(k−1) + Bm·u(k−1) = xm(k)`, i.e. `Δxm(k) = (I − Am⁻¹)·xm(k) + Am⁻¹Bm·u(k−1)`.
    /// Identical to `Measured` while the plant follows the model (the undisturbed plant's own
    /// increments are unchanged), and a state jump enters as a new level, not a rate. Needs
    /// `Am` invertible (always so for a zero-order-hold discretisation, `Am = e^(A·T)`). For
    /// plants whose state is deviation from a rest that does not move with the disturbance
    /// (a quarter car in relative coordinates).
    Model,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            np: default_np(),
            nc: default_nc(),
            ru: default_ru(),
            qy: default_qy(),
            input_scale: Vec::new(),
            output_scale: Vec::new(),
            constraint_scale: Vec::new(),
            u_min: Vec::new(),
            u_max: Vec::new(),
            du_min: Vec::new(),
            du_max: Vec::new(),
            z_min: Vec::new(),
            z_max: Vec::new(),
            soft_constraint_weight: None,
            increment: StateIncrement::Measured,
            solver: MpcSolverConfig::default(),
        }
    }
}

/// An MPC configuration or model error, naming the parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MpcConfigError {
    /// `increment = "model"` with a singular `Am`.
    #[error("mpc.increment: \"model\" needs an invertible model matrix a")]
    Increment,
    /// `np`.
    #[error("mpc.np: must be in 1..={MAX_HORIZON}")]
    Np,
    /// `nc`.
    #[error("mpc.nc: must be in 1..=np")]
    Nc,
    /// `ru`.
    #[error("mpc.ru: must be finite and > 0")]
    Ru,
    /// `qy`.
    #[error("mpc.qy: must be finite and >= 0")]
    Qy,
    /// `input_scale`.
    #[error("mpc.input_scale: must be empty or one finite value > 0 per input")]
    InputScale,
    /// `output_scale`.
    #[error("mpc.output_scale: must be empty or one finite value > 0 per output")]
    OutputScale,
    /// `constraint_scale`.
    #[error("mpc.constraint_scale: must be empty or one finite value > 0 per constrained quantity")]
    ConstraintScale,
    /// `u_min`.
    #[error("mpc.u_min: must be empty or one value per input, not NaN, not +inf")]
    UMin,
    /// `u_max`.
    #[error("mpc.u_max: must be empty or one value per input, not NaN, not -inf, >= u_min")]
    UMax,
    /// `du_min`.
    #[error("mpc.du_min: must be empty or one value <= 0 per input, not NaN")]
    DuMin,
    /// `du_max`.
    #[error("mpc.du_max: must be empty or one value >= 0 per input, not NaN")]
    DuMax,
    /// `z_min`.
    #[error("mpc.z_min: must be empty or one value per constrained quantity, not NaN, not +inf")]
    ZMin,
    /// `z_max`.
    #[error(
        "mpc.z_max: must be empty or one value per constrained quantity, not NaN, not -inf, >= z_min"
    )]
    ZMax,
    /// `soft_constraint_weight`.
    #[error("mpc.soft_constraint_weight: must be finite and > 0")]
    SoftConstraintWeight,
    /// `solver.max_iter`.
    #[error("mpc.solver.max_iter: must be >= 1")]
    SolverMaxIter,
    /// `solver.tolerance`.
    #[error("mpc.solver.tolerance: must be finite and in (0, 1e-2]")]
    SolverTolerance,
    /// The model's `a` is not square, empty, larger than the limit, or not finite.
    #[error("mpc model a: must be square, finite, 1..={MAX_STATES} states")]
    ModelA,
    /// The model's `b` has the wrong row count, no columns, too many, or is not finite.
    #[error("mpc model b: must be nx x nu, finite, 1..={MAX_INPUTS} inputs")]
    ModelB,
    /// The model's `c`.
    #[error("mpc model c: must be ny x nx, finite, 1..={MAX_OUTPUTS} outputs")]
    ModelC,
    /// The model's `d`.
    #[error("mpc model d: must be ny x nu and finite")]
    ModelD,
    /// The constrained-output map `c`.
    #[error("mpc constraint c: must be nz x nx, finite, 1..={MAX_OUTPUTS} rows")]
    ConstraintC,
    /// The constrained-output map `d`.
    #[error("mpc constraint d: must be nz x nu and finite")]
    ConstraintD,
    /// `z_min`/`z_max` given without a constrained-output map, or the reverse.
    #[error("mpc.z_min/z_max: need a constrained-output map (and it needs bounds)")]
    ConstraintMissing,
    /// The QP solver rejected the problem at set-up.
    #[error("mpc: the QP solver rejected the problem at set-up")]
    SolverSetup,
    /// The sample time of a vehicle model is not finite and positive.
    #[error("mpc sample time: must be finite and > 0 s")]
    SampleTime,
    /// The vehicle parameters do not make a valid model.
    #[error("mpc vehicle: the vehicle parameters are invalid")]
    Vehicle,
}

/// How a tick's move was obtained.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum MpcPath {
    /// No constraints configured: closed-form optimum.
    #[default]
    Unconstrained,
    /// Constraints configured but the closed-form optimum satisfies them.
    UnconstrainedFeasible,
    /// The QP was solved by `clarabel`.
    Solver,
    /// `clarabel` failed (see [`MpcOutput::solves`]) after the polish had certified its guess
    /// of the active rows: that guess, the full QP's exact optimum, was used.
    Certified,
    /// `clarabel` failed; the clipped closed-form optimum was used.
    Fallback,
    /// The input had the wrong dimensions; the previous input is held.
    InvalidInput,
}

/// Input of one tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MpcInput {
    /// Plant state `xm(k)` (estimated), physical units, length nx.
    pub state: heapless::Vec<f64, MAX_STATES>,
    /// Setpoint for each output, held over the horizon, physical units, length ny.
    pub setpoint: heapless::Vec<f64, MAX_OUTPUTS>,
}

impl MpcInput {
    /// Builds an input from slices; `None` if one is longer than the fixed capacity.
    #[must_use]
    pub fn from_slices(state: &[f64], setpoint: &[f64]) -> Option<Self> {
        Some(Self {
            state: heapless::Vec::from_slice(state).ok()?,
            setpoint: heapless::Vec::from_slice(setpoint).ok()?,
        })
    }
}

/// Output of one tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MpcOutput {
    /// Input to apply, `u(k) = u(k−1) + Δu(k)`, physical units.
    pub u: heapless::Vec<f64, MAX_INPUTS>,
    /// The applied move `Δu(k)`, physical units.
    pub du: heapless::Vec<f64, MAX_INPUTS>,
    /// Cost `J` of the chosen `ΔU` (scaled units; excludes the slack penalty).
    pub cost: f64,
    /// Slack of the soft output constraints (scaled units; 0 when hard or not needed).
    pub slack: f64,
    /// How the move was obtained.
    pub path: MpcPath,
    /// Interior-point iterations (0 when the solver was not called), summed over the solves.
    pub iterations: u32,
    /// `clarabel` solves this tick (0, 1, or with screening one per screening round).
    pub solves: u32,
    /// Inequality rows on `ΔU` in the last QP given to `clarabel` (without the slack row and
    /// the unused rows of a reduced QP; 0 when the solver was not called).
    pub qp_rows: usize,
    /// The move sequence is the verified exact optimum of the active-set polish.
    pub polished: bool,
}

/// A validated MPC: all horizon matrices precomputed.
#[derive(Debug, Clone)]
pub struct Mpc {
    config: MpcConfig,
    nx: usize,
    nu: usize,
    ny: usize,
    nz: usize,
    /// `[Cs; Czs]` (scaled output and constraint maps), (ny+nz) × nx.
    cw: DMatrix<f64>,
    u_scale: DVector<f64>,
    y_scale: DVector<f64>,
    /// [`StateIncrement::Model`]: `I − Am⁻¹` (nx × nx) and `Am⁻¹·Bm·diag(u_scale)` (nx × nu,
    /// on the scaled input); empty for `Measured`.
    inc_x: DMatrix<f64>,
    inc_u: DMatrix<f64>,
    /// `F` for the tracked outputs, Np·ny × na.
    f_y: DMatrix<f64>,
    /// `Φ` for the tracked outputs, Np·ny × Nc·nu.
    phi_y: DMatrix<f64>,
    /// `Γ` for the tracked outputs, Np·ny × nu.
    gamma_y: DMatrix<f64>,
    /// `ΦᵀQy`, Nc·nu × Np·ny.
    phit_q: DMatrix<f64>,
    /// `K = H⁻¹ΦᵀQy`.
    gain: DMatrix<f64>,
    /// Constraint rows on `ΔU` (m × Nc·nu): `A·ΔU ≤ b0 + Bu·u(k−1) + Bx·x`.
    a_du: DMatrix<f64>,
    b0: DVector<f64>,
    b_u: DMatrix<f64>,
    b_x: DMatrix<f64>,
    u_min_s: DVector<f64>,
    u_max_s: DVector<f64>,
    du_min_s: DVector<f64>,
    du_max_s: DVector<f64>,
    /// QP data (decision vector `[ΔU; ε]`), built once.
    qp_p: CscMatrix<f64>,
    qp_a: CscMatrix<f64>,
    settings: DefaultSettings<f64>,
    /// Rows `soft_rows` of `a_du` are the output constraints (widened by `ε` when soft).
    soft_rows: std::ops::Range<usize>,
    /// Constraint screening: the row capacities of the reduced QPs, ascending (empty: no
    /// screening), their constraint patterns, and their solver settings.
    reduced_caps: Vec<usize>,
    reduced_a: Vec<CscMatrix<f64>>,
    reduced_p: CscMatrix<f64>,
    reduced_settings: DefaultSettings<f64>,
    /// The constraint rows in the reduced QPs' variable `v = Lᵀ·ΔU` (`H = L·Lᵀ`), one per
    /// column: `(A·L⁻ᵀ)ᵀ`, nv × m.
    a_v_t: DMatrix<f64>,
    /// `L⁻¹ΦᵀQy`: the reduced QPs' linear term is `−L⁻¹ΦᵀQy·e`.
    q_v_map: DMatrix<f64>,
    /// `L⁻ᵀ`: `ΔU = L⁻ᵀ·v`.
    l_inv_t: DMatrix<f64>,
    /// Polish: `Â·D⁻¹·Âᵀ` over every row and the slack row (index m), (m+1)², when the polish
    /// is on (else empty).
    gram_all: DMatrix<f64>,
}

/// A reduced QP of constraint screening: `cap` slots for rows of the full QP (dense over the
/// decision vector, so any row fits any slot; an unused slot is the row `0 ≤ 1`), then the
/// slack row `−ε ≤ 0` when the output constraints are soft.
struct ReducedQp {
    cap: usize,
    solver: DefaultSolver<f64>,
    // `Vec` because clarabel's `update_A`/`update_b` take `&Vec<f64>` (a sized type).
    a_nz: Vec<f64>,
    b: Vec<f64>,
}

/// Per-instance state: previous plant state and input, workspaces, and the QP solver.
pub struct MpcState {
    solver: Option<DefaultSolver<f64>>,
    reduced: Vec<ReducedQp>,
    /// Rows of the current screening set, and a flag per row of the full QP.
    selected: Vec<usize>,
    chosen: Vec<bool>,
    du_try: DVector<f64>,
    q_v: Vec<f64>,
    /// Active-set polish: the active rows, the Gram matrix and the multipliers.
    act: Vec<usize>,
    gram: Vec<f64>,
    lam: Vec<f64>,
    v_work: DVector<f64>,
    /// Polish: `A·L⁻ᵀ·q_v` per row, this tick.
    aq: DVector<f64>,
    /// Screening: the rows active at the last screened optimum.
    warm: Vec<usize>,
    xm: DVector<f64>,
    xm_prev: DVector<f64>,
    u_prev_s: DVector<f64>,
    x: DVector<f64>,
    rs: DVector<f64>,
    e: DVector<f64>,
    resid: DVector<f64>,
    du_seq: DVector<f64>,
    // `Vec` because clarabel's `update_q`/`update_b` take `&Vec<f64>` (a sized type).
    q: Vec<f64>,
    b: Vec<f64>,
    a_du_work: DVector<f64>,
    initialized: bool,
}

impl std::fmt::Debug for MpcState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcState")
            .field("has_solver", &self.solver.is_some())
            .field("xm_prev", &self.xm_prev.as_slice())
            .field("u_prev_scaled", &self.u_prev_s.as_slice())
            .field("delta_u_sequence", &self.du_seq.as_slice())
            .field("initialized", &self.initialized)
            .finish_non_exhaustive()
    }
}

impl MpcState {
    /// The last optimal move sequence `ΔU` (length Nc·nu, scaled units, move-major:
    /// `[Δu(k); Δu(k+1); …]`).
    #[must_use]
    pub fn delta_u_sequence(&self) -> &[f64] {
        self.du_seq.as_slice()
    }

    /// The last augmented state `x = [Δxm; y; z]` used (scaled `y`, `z`).
    #[must_use]
    pub fn augmented_state(&self) -> &[f64] {
        self.x.as_slice()
    }
}

fn all_finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Expands an optional per-signal vector to length `n` with `default`, checking each entry.
fn per_signal(v: &[f64], n: usize, default: f64, ok: impl Fn(f64) -> bool) -> Option<DVector<f64>> {
    if v.is_empty() {
        return Some(DVector::from_element(n, default));
    }
    if v.len() != n || !v.iter().all(|&x| ok(x)) {
        return None;
    }
    Some(DVector::from_column_slice(v))
}

/// Row capacities of the reduced QPs of constraint screening: every fourth count up to 32,
/// then every eighth, below `m` (each unused row slot costs as much as a used one in the
/// KKT factor, so the steps are fine).
fn reduced_capacities(m: usize) -> Vec<usize> {
    let mut caps = Vec::new();
    let mut cap = 4;
    while cap < m {
        caps.push(cap);
        cap += if cap < 32 { 4 } else { 8 };
    }
    caps
}

/// The rows a `clarabel` solution holds active (dual above slack) into `act`: slot `i` of its
/// QP holds row `rows[i]`, and slot `slack_slot` (if any) the slack row, reported as `m`.
fn active_rows(
    solver: &DefaultSolver<f64>,
    rows: impl Iterator<Item = usize>,
    slack_slot: Option<usize>,
    m: usize,
    act: &mut Vec<usize>,
) {
    let sol = &solver.solution;
    act.clear();
    for (i, r) in rows.enumerate() {
        if sol.z[i] > sol.s[i] {
            act.push(r);
        }
    }
    if let Some(i) = slack_slot
        && sol.z[i] > sol.s[i]
    {
        act.push(m);
    }
}

/// Screening rounds before a tick gives up and solves the full QP (bounds the tick's time;
/// one round is the rule, measured).
const MAX_SCREENING_ROUNDS: usize = 4;

/// Solver work of one tick.
#[derive(Debug, Default, Clone, Copy)]
struct QpTally {
    iterations: u32,
    solves: u32,
    rows: usize,
    slack: f64,
    polished: bool,
    /// `clarabel` failed and the polish's certified guess answered the tick.
    certified_fallback: bool,
}

/// Solves `G·x = r` in place for a symmetric positive definite `G` (n × n, column-major, both
/// triangles; overwritten by its Cholesky factor). `false` if `G` is not numerically positive
/// definite.
fn cholesky_solve(g: &mut [f64], n: usize, x: &mut [f64]) -> bool {
    let diag_max = (0..n).fold(0.0_f64, |a, i| a.max(g[i + i * n]));
    for j in 0..n {
        let mut d = g[j + j * n];
        for k in 0..j {
            d -= g[j + k * n] * g[j + k * n];
        }
        // (NaN fails too.)
        if d.is_nan() || d <= 1e-12 * diag_max {
            return false;
        }
        let d = d.sqrt();
        g[j + j * n] = d;
        for i in j + 1..n {
            let mut v = g[i + j * n];
            for k in 0..j {
                v -= g[i + k * n] * g[j + k * n];
            }
            g[i + j * n] = v / d;
        }
    }
    for i in 0..n {
        let mut v = x[i];
        for k in 0..i {
            v -= g[i + k * n] * x[k];
        }
        x[i] = v / g[i + i * n];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in i + 1..n {
            v -= g[k + i * n] * x[k];
        }
        x[i] = v / g[i + i * n];
    }
    true
}

/// Constraint pattern of a reduced QP with `cap` row slots over `nv` moves, then the slack
/// column and row when `soft`: every slot row dense (values written per solve), the slack
/// row `−ε ≤ 0`.
fn reduced_pattern(cap: usize, nv: usize, soft: bool) -> CscMatrix<f64> {
    let n = nv + usize::from(soft);
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        let rows = if j < nv { cap } else { cap + 1 };
        for i in 0..rows {
            rowval.push(i);
            nzval.push(if i == cap { -1.0 } else { 0.0 });
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(cap + usize::from(soft), n, colptr, rowval, nzval)
}

/// Upper-triangular part of a dense symmetric matrix as CSC (entries that are exactly zero
/// dropped; the pattern never changes afterwards).
fn dense_to_csc(m: &DMatrix<f64>, upper_only: bool) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(m.ncols() + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..m.ncols() {
        let rows = if upper_only { j + 1 } else { m.nrows() };
        for i in 0..rows {
            let v = m[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m.nrows(), m.ncols(), colptr, rowval, nzval)
}

/// Prediction matrices for outputs `C_sel·x(k+i) + D_sel·u(k+i)`, `i = 1..=np`, of the
/// augmented system `(a, b)`: returns `(F, Φ, Γ)`.
fn predictor(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c_sel: &DMatrix<f64>,
    d_sel: &DMatrix<f64>,
    np: usize,
    nc: usize,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let r = c_sel.nrows();
    let na = a.nrows();
    let nu = b.ncols();
    let mut f = DMatrix::zeros(np * r, na);
    let mut phi = DMatrix::zeros(np * r, nc * nu);
    let mut gamma = DMatrix::zeros(np * r, nu);
    // markov[i] = C·A^i·B for i = 0..np-1
    let mut ca = c_sel.clone(); // C·A^(i) as we go
    let mut markov = Vec::with_capacity(np);
    for _ in 0..np {
        markov.push(&ca * b);
        ca = &ca * a;
    }
    let mut ca_pow = c_sel * a; // C·A^1
    for i in 1..=np {
        let row = (i - 1) * r;
        f.view_mut((row, 0), (r, na)).copy_from(&ca_pow);
        ca_pow = &ca_pow * a;
        gamma.view_mut((row, 0), (r, nu)).copy_from(d_sel);
        for j in 0..nc {
            let mut blk = DMatrix::zeros(r, nu);
            if j < i {
                blk += &markov[i - 1 - j];
            }
            if j <= i {
                blk += d_sel;
            }
            phi.view_mut((row, j * nu), (r, nu)).copy_from(&blk);
        }
    }
    (f, phi, gamma)
}

impl Mpc {
    /// Validates the configuration against the model, and precomputes the horizon matrices
    /// and the QP data. `constraint` is the map of the quantities bounded by `z_min`/`z_max`.
    ///
    /// # Errors
    /// The first parameter or model matrix out of range.
    #[allow(clippy::too_many_lines)]
    pub fn new(
        config: MpcConfig,
        model: &LtiModel,
        constraint: Option<&LinearOutput>,
    ) -> Result<Self, MpcConfigError> {
        use MpcConfigError as E;
        let c = &config;
        if c.np == 0 || c.np > MAX_HORIZON {
            return Err(E::Np);
        }
        if c.nc == 0 || c.nc > c.np {
            return Err(E::Nc);
        }
        if !finite_pos(c.ru) {
            return Err(E::Ru);
        }
        if !finite_nonneg(c.qy) {
            return Err(E::Qy);
        }
        let nx = model.a.nrows();
        if nx == 0 || nx > MAX_STATES || model.a.ncols() != nx || !all_finite(&model.a) {
            return Err(E::ModelA);
        }
        let nu = model.b.ncols();
        if model.b.nrows() != nx || nu == 0 || nu > MAX_INPUTS || !all_finite(&model.b) {
            return Err(E::ModelB);
        }
        let ny = model.c.nrows();
        if model.c.ncols() != nx || ny == 0 || ny > MAX_OUTPUTS || !all_finite(&model.c) {
            return Err(E::ModelC);
        }
        let dm = match &model.d {
            None => DMatrix::zeros(ny, nu),
            Some(d) if d.nrows() == ny && d.ncols() == nu && all_finite(d) => d.clone(),
            Some(_) => return Err(E::ModelD),
        };
        let (cz, dz) = match constraint {
            None => (DMatrix::zeros(0, nx), DMatrix::zeros(0, nu)),
            Some(lo) => {
                let nz = lo.c.nrows();
                if lo.c.ncols() != nx || nz == 0 || nz > MAX_OUTPUTS || !all_finite(&lo.c) {
                    return Err(E::ConstraintC);
                }
                let dz = match &lo.d {
                    None => DMatrix::zeros(nz, nu),
                    Some(d) if d.nrows() == nz && d.ncols() == nu && all_finite(d) => d.clone(),
                    Some(_) => return Err(E::ConstraintD),
                };
                (lo.c.clone(), dz)
            }
        };
        let nz = cz.nrows();
        if nz > 0 && c.z_min.is_empty() && c.z_max.is_empty() {
            return Err(E::ConstraintMissing);
        }
        if nz == 0 && (!c.z_min.is_empty() || !c.z_max.is_empty()) {
            return Err(E::ConstraintMissing);
        }

        let u_scale = per_signal(&c.input_scale, nu, 1.0, finite_pos).ok_or(E::InputScale)?;
        let y_scale = per_signal(&c.output_scale, ny, 1.0, finite_pos).ok_or(E::OutputScale)?;
        let z_scale =
            per_signal(&c.constraint_scale, nz, 1.0, finite_pos).ok_or(E::ConstraintScale)?;
        let not_nan = |x: f64| !x.is_nan();
        let u_min = per_signal(&c.u_min, nu, f64::NEG_INFINITY, |x| {
            not_nan(x) && x != f64::INFINITY
        })
        .ok_or(E::UMin)?;
        let u_max = per_signal(&c.u_max, nu, f64::INFINITY, |x| {
            not_nan(x) && x != f64::NEG_INFINITY
        })
        .ok_or(E::UMax)?;
        if u_min.iter().zip(u_max.iter()).any(|(lo, hi)| lo > hi) {
            return Err(E::UMax);
        }
        let du_min = per_signal(&c.du_min, nu, f64::NEG_INFINITY, |x| not_nan(x) && x <= 0.0)
            .ok_or(E::DuMin)?;
        let du_max =
            per_signal(&c.du_max, nu, f64::INFINITY, |x| not_nan(x) && x >= 0.0).ok_or(E::DuMax)?;
        let z_min = per_signal(&c.z_min, nz, f64::NEG_INFINITY, |x| {
            not_nan(x) && x != f64::INFINITY
        })
        .ok_or(E::ZMin)?;
        let z_max = per_signal(&c.z_max, nz, f64::INFINITY, |x| {
            not_nan(x) && x != f64::NEG_INFINITY
        })
        .ok_or(E::ZMax)?;
        if z_min.iter().zip(z_max.iter()).any(|(lo, hi)| lo > hi) {
            return Err(E::ZMax);
        }
        if let Some(w) = c.soft_constraint_weight
            && !finite_pos(w)
        {
            return Err(E::SoftConstraintWeight);
        }
        if c.solver.max_iter == 0 {
            return Err(E::SolverMaxIter);
        }
        if !(c.solver.tolerance.is_finite()
            && c.solver.tolerance > 0.0
            && c.solver.tolerance <= 1e-2)
        {
            return Err(E::SolverTolerance);
        }

        // Scaled model: u = Su·u_s, y_s = Sy⁻¹·y, z_s = Sz⁻¹·z.
        let su = DMatrix::from_diagonal(&u_scale);
        let sy_inv = DMatrix::from_diagonal(&y_scale.map(|v| 1.0 / v));
        let sz_inv = DMatrix::from_diagonal(&z_scale.map(|v| 1.0 / v));
        let bs = &model.b * &su;
        let cs = &sy_inv * &model.c;
        let ds = &sy_inv * &dm * &su;
        let czs = &sz_inv * &cz;
        let dzs = &sz_inv * &dz * &su;

        // Augmented system x = [Δxm; y; z].
        let nw = ny + nz;
        let na = nx + nw;
        let mut cw = DMatrix::zeros(nw, nx);
        cw.view_mut((0, 0), (ny, nx)).copy_from(&cs);
        cw.view_mut((ny, 0), (nz, nx)).copy_from(&czs);
        let mut a_aug = DMatrix::zeros(na, na);
        a_aug.view_mut((0, 0), (nx, nx)).copy_from(&model.a);
        a_aug
            .view_mut((nx, 0), (nw, nx))
            .copy_from(&(&cw * &model.a));
        a_aug
            .view_mut((nx, nx), (nw, nw))
            .copy_from(&DMatrix::identity(nw, nw));
        let mut b_aug = DMatrix::zeros(na, nu);
        b_aug.view_mut((0, 0), (nx, nu)).copy_from(&bs);
        b_aug.view_mut((nx, 0), (nw, nu)).copy_from(&(&cw * &bs));
        let mut c_y = DMatrix::zeros(ny, na);
        c_y.view_mut((0, nx), (ny, ny))
            .copy_from(&DMatrix::identity(ny, ny));
        let mut c_z = DMatrix::zeros(nz, na);
        c_z.view_mut((0, nx + ny), (nz, nz))
            .copy_from(&DMatrix::identity(nz, nz));

        let (np, nc) = (c.np, c.nc);
        let (f_y, phi_y, gamma_y) = predictor(&a_aug, &b_aug, &c_y, &ds, np, nc);
        let (f_z, phi_z, gamma_z) = predictor(&a_aug, &b_aug, &c_z, &dzs, np, nc);

        let nv = nc * nu;
        let phit_q = phi_y.transpose() * c.qy;
        let hess = &phit_q * &phi_y + DMatrix::identity(nv, nv) * c.ru;
        let chol = nalgebra::Cholesky::new(hess.clone()).ok_or(E::Ru)?;
        let gain = chol.solve(&phit_q);

        // Constraint rows, scaled: A·ΔU ≤ b0 + Bu·u_prev_s + Bx·x.
        let u_min_s = u_min.component_div(&u_scale);
        let u_max_s = u_max.component_div(&u_scale);
        let du_min_s = du_min.component_div(&u_scale);
        let du_max_s = du_max.component_div(&u_scale);
        let z_min_s = z_min.component_div(&z_scale);
        let z_max_s = z_max.component_div(&z_scale);

        let mut rows_a: Vec<DVector<f64>> = Vec::new();
        let mut rows_b0: Vec<f64> = Vec::new();
        let mut rows_bu: Vec<DVector<f64>> = Vec::new();
        let mut rows_bx: Vec<DVector<f64>> = Vec::new();
        // Absolute input bounds over the control horizon.
        for j in 0..nc {
            for m in 0..nu {
                let mut a_row = DVector::zeros(nv);
                for l in 0..=j {
                    a_row[l * nu + m] = 1.0;
                }
                let mut e_m = DVector::zeros(nu);
                e_m[m] = 1.0;
                if u_max_s[m].is_finite() {
                    rows_a.push(a_row.clone());
                    rows_b0.push(u_max_s[m]);
                    rows_bu.push(-&e_m);
                    rows_bx.push(DVector::zeros(na));
                }
                if u_min_s[m].is_finite() {
                    rows_a.push(-&a_row);
                    rows_b0.push(-u_min_s[m]);
                    rows_bu.push(e_m.clone());
                    rows_bx.push(DVector::zeros(na));
                }
            }
        }
        // Input-rate bounds.
        for j in 0..nc {
            for m in 0..nu {
                let mut a_row = DVector::zeros(nv);
                a_row[j * nu + m] = 1.0;
                if du_max_s[m].is_finite() {
                    rows_a.push(a_row.clone());
                    rows_b0.push(du_max_s[m]);
                    rows_bu.push(DVector::zeros(nu));
                    rows_bx.push(DVector::zeros(na));
                }
                if du_min_s[m].is_finite() {
                    rows_a.push(-&a_row);
                    rows_b0.push(-du_min_s[m]);
                    rows_bu.push(DVector::zeros(nu));
                    rows_bx.push(DVector::zeros(na));
                }
            }
        }
        // Linear output constraints over the prediction horizon.
        let soft_start = rows_a.len();
        for i in 0..np {
            for s in 0..nz {
                let r = i * nz + s;
                let phi_row = phi_z.row(r).transpose();
                let f_row = f_z.row(r).transpose();
                let g_row = gamma_z.row(r).transpose();
                if z_max_s[s].is_finite() {
                    rows_a.push(phi_row.clone());
                    rows_b0.push(z_max_s[s]);
                    rows_bu.push(-&g_row);
                    rows_bx.push(-&f_row);
                }
                if z_min_s[s].is_finite() {
                    rows_a.push(-&phi_row);
                    rows_b0.push(-z_min_s[s]);
                    rows_bu.push(g_row.clone());
                    rows_bx.push(f_row.clone());
                }
            }
        }
        let soft_rows = soft_start..rows_a.len();
        let m = rows_a.len();
        let soft = c.soft_constraint_weight.filter(|_| !soft_rows.is_empty());
        let mut a_du = DMatrix::zeros(m, nv);
        let mut b_u = DMatrix::zeros(m, nu);
        let mut b_x = DMatrix::zeros(m, na);
        for r in 0..m {
            a_du.row_mut(r).copy_from(&rows_a[r].transpose());
            b_u.row_mut(r).copy_from(&rows_bu[r].transpose());
            b_x.row_mut(r).copy_from(&rows_bx[r].transpose());
        }
        let b0 = DVector::from_vec(rows_b0);

        // QP data: decision [ΔU; ε] when soft, else ΔU.
        let n_dec = nv + usize::from(soft.is_some());
        let m_qp = m + usize::from(soft.is_some());
        let mut p_dense = DMatrix::zeros(n_dec, n_dec);
        p_dense.view_mut((0, 0), (nv, nv)).copy_from(&hess);
        let mut a_dense = DMatrix::zeros(m_qp, n_dec);
        a_dense.view_mut((0, 0), (m, nv)).copy_from(&a_du);
        if let Some(w) = soft {
            p_dense[(nv, nv)] = w;
            for r in soft_rows.clone() {
                a_dense[(r, nv)] = -1.0;
            }
            a_dense[(m, nv)] = -1.0;
        }
        let qp_p = dense_to_csc(&p_dense, true);
        let qp_a = dense_to_csc(&a_dense, false);
        let settings = DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: c.solver.max_iter,
            tol_gap_abs: c.solver.tolerance,
            tol_gap_rel: c.solver.tolerance,
            tol_feas: c.solver.tolerance,
            iterative_refinement_enable: c.solver.iterative_refinement,
            equilibrate_enable: c.solver.equilibrate,
            ..DefaultSettings::default()
        };
        // Reduced QPs of constraint screening (a larger set than the largest goes to the full
        // QP). Their rows change every solve, so a scaling computed at set-up would not fit
        // them: they are solved unequilibrated (the signal scales make the data O(1)).
        let reduced_caps = if c.solver.screening {
            reduced_capacities(m)
        } else {
            Vec::new()
        };
        let reduced_a = reduced_caps
            .iter()
            .map(|&cap| reduced_pattern(cap, nv, soft.is_some()))
            .collect();
        // The reduced QPs are posed in `v = Lᵀ·ΔU` with `H = L·Lᵀ`: `½ΔUᵀHΔU + qᵀΔU =
        // ½vᵀv + (L⁻¹q)ᵀv` and `A·ΔU = (A·L⁻ᵀ)·v` — the same QP, with a diagonal Hessian,
        // so the KKT factor of a few dense rows stays small.
        let l_inv = chol
            .l()
            .solve_lower_triangular(&DMatrix::identity(nv, nv))
            .ok_or(E::Ru)?;
        let a_v_t = &l_inv * a_du.transpose();
        let q_v_map = &l_inv * &phit_q;
        let l_inv_t = l_inv.transpose();
        let mut p_v = DMatrix::identity(n_dec, n_dec);
        if let Some(w) = soft {
            p_v[(nv, nv)] = w;
        }
        let reduced_p = dense_to_csc(&p_v, true);
        // Polish: row r of the QP in [v; ε] is [a_v_t column r, c_r] (c_r = −1 on the soft
        // rows and the slack row), so Â·D⁻¹·Âᵀ = WᵀW with column r of W [a_v_t column r;
        // c_r/√ρ].
        let gram_all = if c.solver.polish {
            let mut w = DMatrix::zeros(nv + 1, m + 1);
            w.view_mut((0, 0), (nv, m)).copy_from(&a_v_t);
            if let Some(rho) = soft {
                for r in soft_rows.clone().chain(std::iter::once(m)) {
                    w[(nv, r)] = -1.0 / rho.sqrt();
                }
            }
            w.transpose() * w
        } else {
            DMatrix::zeros(0, 0)
        };
        let reduced_settings = DefaultSettings {
            equilibrate_enable: false,
            ..settings.clone()
        };

        let (inc_x, inc_u) = match c.increment {
            StateIncrement::Measured => (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0)),
            StateIncrement::Model => {
                let a_inv = model.a.clone().try_inverse().ok_or(E::Increment)?;
                if !all_finite(&a_inv) {
                    return Err(E::Increment);
                }
                let inc_x = DMatrix::identity(nx, nx) - &a_inv;
                let inc_u = &a_inv * &model.b * DMatrix::from_diagonal(&u_scale);
                (inc_x, inc_u)
            }
        };
        let mpc = Self {
            config,
            nx,
            nu,
            ny,
            nz,
            cw,
            u_scale,
            y_scale,
            inc_x,
            inc_u,
            f_y,
            phi_y,
            gamma_y,
            phit_q,
            gain,
            a_du,
            b0,
            b_u,
            b_x,
            u_min_s,
            u_max_s,
            du_min_s,
            du_max_s,
            qp_p,
            qp_a,
            settings,
            soft_rows,
            reduced_caps,
            reduced_a,
            reduced_p,
            reduced_settings,
            a_v_t,
            q_v_map,
            l_inv_t,
            gram_all,
        };
        if m > 0 {
            mpc.build_solver().ok_or(E::SolverSetup)?;
            for i in 0..mpc.reduced_caps.len() {
                mpc.build_reduced(i).ok_or(E::SolverSetup)?;
            }
        }
        Ok(mpc)
    }

    fn soft(&self) -> bool {
        self.qp_p.n > self.phi_y.ncols()
    }

    fn build_solver(&self) -> Option<DefaultSolver<f64>> {
        let n = self.qp_p.n;
        let m = self.qp_a.m;
        let q = vec![0.0; n];
        let mut b = vec![0.0; m];
        b[..self.b0.len()].copy_from_slice(self.b0.as_slice());
        let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(m)];
        DefaultSolver::new(
            &self.qp_p,
            &q,
            &self.qp_a,
            &b,
            &cones,
            self.settings.clone(),
        )
        .ok()
    }

    fn build_reduced(&self, i: usize) -> Option<ReducedQp> {
        let cap = self.reduced_caps[i];
        let a = &self.reduced_a[i];
        let soft = self.soft();
        let mut b = vec![1.0; a.m];
        if soft {
            b[cap] = 0.0;
        }
        let q = vec![0.0; self.qp_p.n];
        let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(a.m)];
        let solver = DefaultSolver::new(
            &self.reduced_p,
            &q,
            a,
            &b,
            &cones,
            self.reduced_settings.clone(),
        )
        .ok()?;
        Some(ReducedQp {
            cap,
            solver,
            a_nz: a.nzval.clone(),
            b,
        })
    }

    /// After a solve whose active rows are in `state.act`: the polish (when configured)
    /// replaces the move sequence by the certified optimum. The next tick's first screening
    /// set (of the `m` constraint rows) is the certified active set, or clarabel's active rows
    /// when the polish does not certify (its working set is then only a failed guess).
    fn polish_and_remember(&self, state: &mut MpcState, tally: &mut QpTally, m: usize) {
        state.warm.clear();
        state.warm.extend(state.act.iter().filter(|&&r| r < m));
        if self.config.solver.polish
            && let Some(eps) = self.polish(state)
        {
            state.du_seq.copy_from(&state.du_try);
            tally.slack = eps;
            tally.polished = true;
            state.warm.clear();
            state.warm.extend(state.act.iter().filter(|&&r| r < m));
        }
    }

    /// Solves the full QP (every row) with `q` and `b` already in `state`; on success writes
    /// the moves into `state.du_seq`.
    fn solve_full(&self, state: &mut MpcState, tally: &mut QpTally) -> bool {
        let nv = self.phi_y.ncols();
        let Some(solver) = state.solver.as_mut() else {
            return false;
        };
        if solver.update_q(&state.q).is_err() || solver.update_b(&state.b).is_err() {
            return false;
        }
        solver.solve();
        tally.solves += 1;
        tally.iterations += solver.solution.iterations;
        tally.rows = self.a_du.nrows();
        if !matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return false;
        }
        state.du_seq.copy_from_slice(&solver.solution.x[..nv]);
        tally.slack = if self.soft() {
            solver.solution.x[nv].max(0.0)
        } else {
            0.0
        };
        if self.config.solver.polish || !state.reduced.is_empty() {
            let m = self.a_du.nrows();
            active_rows(solver, 0..m, self.soft().then_some(m), m, &mut state.act);
            self.polish_and_remember(state, tally, m);
        }
        true
    }

    /// Active-set polish (the QP in `v = Lᵀ·ΔU`, decision `x = [v; ε]`, Hessian
    /// `D = diag(I, ρ)`, linear term `q_v`), started from the working rows in `state.act`
    /// (e.g. those the interior-point solution holds active; row index `m` is the slack row
    /// `−ε ≤ 0`). With the
    /// working rows `Â·x ≤ b̂` as equalities, the optimality conditions `D·x + q_v + Âᵀλ = 0`,
    /// `Â·x = b̂` give `(Â·D⁻¹·Âᵀ)·λ = −b̂ − Â·D⁻¹·q_v` and `x = −D⁻¹·(q_v + Âᵀλ)`. A row
    /// with a negative multiplier leaves the working set, or else the most violated row joins
    /// it (an active-set step), until every multiplier is `≥ 0` and `x` satisfies every
    /// row of the full QP: then `x` meets the KKT conditions of the (convex) full QP and is
    /// its exact optimum: its moves are left in `state.du_try`, its working set (the active
    /// rows) in `state.act`, and its slack is returned. `None` when the working set does not
    /// settle within a few steps or its rows are dependent.
    fn polish(&self, state: &mut MpcState) -> Option<f64> {
        let nv = self.phi_y.ncols();
        let m = self.a_du.nrows();
        let rho = self.config.soft_constraint_weight.filter(|_| self.soft());
        let inv_rho = rho.map_or(0.0, |w| 1.0 / w);
        let q_eps = if rho.is_some() { state.q_v[nv] } else { 0.0 };
        let n_max = nv + usize::from(rho.is_some());
        if state.act.len() > n_max {
            // More rows than the interior-point solution could hold independent: start afresh.
            state.act.clear();
        }
        let MpcState {
            act,
            gram,
            lam,
            q_v,
            b,
            du_try,
            a_du_work,
            v_work,
            aq: aq_all,
            ..
        } = state;
        let qv = nalgebra::DVectorView::from_slice(&q_v[..nv], nv);
        // Coefficient of ε in row r (0 when hard); the slack row has no `v` part.
        let eps_coef = |r: usize| -> f64 {
            if rho.is_some() && (r == m || self.soft_rows.contains(&r)) {
                -1.0
            } else {
                0.0
            }
        };
        for _ in 0..2 * n_max {
            let na = act.len();
            if na > n_max {
                return None;
            }
            let g = &mut gram[..na * na];
            for (i, &ri) in act.iter().enumerate() {
                for (j, &rj) in act.iter().enumerate() {
                    g[i + j * na] = self.gram_all[(ri, rj)];
                }
                let (b_i, aq) = if ri < m {
                    (b[ri], aq_all[ri])
                } else {
                    (0.0, 0.0)
                };
                lam[i] = -b_i - aq - eps_coef(ri) * q_eps * inv_rho;
            }
            if !cholesky_solve(g, na, &mut lam[..na]) {
                return None;
            }
            let lam = &lam[..na];
            let lam_max = lam.iter().fold(0.0_f64, |a, l| a.max(l.abs()));
            let (i_min, l_min) =
                lam.iter().enumerate().fold(
                    (0, f64::INFINITY),
                    |a, (i, &l)| if l < a.1 { (i, l) } else { a },
                );
            if l_min < -1e-9 * (1.0 + lam_max) {
                act.swap_remove(i_min);
                continue;
            }
            // x = −D⁻¹·(q_v + Âᵀλ); ΔU = L⁻ᵀ·v.
            v_work.copy_from(&qv);
            let mut acc_eps = q_eps;
            for (i, &r) in act.iter().enumerate() {
                if r < m {
                    v_work.axpy(lam[i], &self.a_v_t.column(r), 1.0);
                }
                acc_eps += lam[i] * eps_coef(r);
            }
            v_work.neg_mut();
            let eps = -acc_eps * inv_rho;
            du_try.gemv(1.0, &self.l_inv_t, v_work, 0.0);
            a_du_work.gemv(1.0, &self.a_du, du_try, 0.0);
            // The most violated row outside the working set.
            let mut worst = None;
            let mut worst_by = 0.0;
            if rho.is_some() && eps < -1e-9 && !act.contains(&m) {
                worst = Some(m);
                worst_by = -eps;
            }
            for (r, (ax, b)) in a_du_work.iter().zip(b.iter()).enumerate() {
                let widen = if rho.is_some() && self.soft_rows.contains(&r) {
                    eps
                } else {
                    0.0
                };
                let by = ax - widen - b;
                if by > 1e-9 * (1.0 + b.abs()) && by > worst_by && !act.contains(&r) {
                    worst = Some(r);
                    worst_by = by;
                }
            }
            match worst {
                Some(r) => act.push(r),
                None => return Some(eps.max(0.0)),
            }
        }
        None
    }

    /// Constraint screening. The QP is convex, so the optimum of the QP with a subset `S` of
    /// the rows is the optimum of the full QP whenever it satisfies the rows left out (it is
    /// feasible for the full QP and optimal for a relaxation of it). `S` starts as a guess
    /// (below); each round solves the reduced QP, re-checks every row left out on its
    /// result and adds those it violates (and the polish's guess from this result); the
    /// first result violating none is the optimum, then polished. If a solve fails, `S`
    /// outgrows the largest reduced QP or the rounds run out: with a certified guess, that
    /// guess (already in `state.du_seq`) answers the tick ([`MpcPath::Certified`]); without
    /// one `false` (nothing written to `state.du_seq`), and the caller solves the full QP.
    fn solve_screened(&self, state: &mut MpcState, tally: &mut QpTally) -> bool {
        let m = self.a_du.nrows();
        let nv = self.phi_y.ncols();
        let soft = self.soft();
        let tol = self.config.solver.tolerance;
        state.selected.clear();
        state.chosen.fill(false);
        // The guess (never changes the optimum, only the rounds it takes): with the polish,
        // the active rows of a polish started from the previous screened tick's active rows
        // (a running loop's active set changes little from tick to tick; none on a cold
        // tick), when it reaches the full QP's optimum; otherwise the rows `ΔU*` violates and
        // the previous tick's active rows.
        // A certified guess is the full QP's optimum already (its slack and how many of the
        // rows in `selected` are its active rows): kept if clarabel then fails.
        let mut certified = None;
        if self.config.solver.polish {
            state.act.clear();
            state.act.extend_from_slice(&state.warm);
            if let Some(eps) = self.polish(state) {
                for &r in &state.act {
                    if r < m {
                        state.selected.push(r);
                        state.chosen[r] = true;
                    }
                }
                // ΔU* is no longer needed (the guess is made); the certified moves take its
                // place, so every failure below still has the exact optimum to return.
                state.du_seq.copy_from(&state.du_try);
                certified = Some((eps, state.selected.len()));
            }
        }
        if certified.is_none() {
            // `state.du_seq` still holds ΔU* (the polish used `a_du_work`).
            state.a_du_work.gemv(1.0, &self.a_du, &state.du_seq, 0.0);
            for r in 0..m {
                if state.a_du_work[r] > state.b[r] {
                    state.selected.push(r);
                    state.chosen[r] = true;
                }
            }
            for &r in &state.warm {
                if !state.chosen[r] {
                    state.selected.push(r);
                    state.chosen[r] = true;
                }
            }
        }
        state.warm.clear();
        for _ in 0..MAX_SCREENING_ROUNDS {
            let k = state.selected.len();
            let Some(red) = state.reduced.iter_mut().find(|red| red.cap >= k) else {
                return Self::keep_certified(state, tally, certified);
            };
            let cap = red.cap;
            for j in 0..nv {
                let col = &mut red.a_nz[j * cap..(j + 1) * cap];
                for (slot, &r) in col.iter_mut().zip(&state.selected) {
                    *slot = self.a_v_t[(j, r)];
                }
                col[k..].fill(0.0);
            }
            if soft {
                let col = &mut red.a_nz[nv * cap..nv * cap + cap];
                for (slot, &r) in col.iter_mut().zip(&state.selected) {
                    *slot = if self.soft_rows.contains(&r) {
                        -1.0
                    } else {
                        0.0
                    };
                }
                col[k..].fill(0.0);
            }
            for (slot, &r) in red.b.iter_mut().zip(&state.selected) {
                *slot = state.b[r];
            }
            red.b[k..cap].fill(1.0);
            let solver = &mut red.solver;
            if solver.update_A(&red.a_nz).is_err()
                || solver.update_q(&state.q_v).is_err()
                || solver.update_b(&red.b).is_err()
            {
                return Self::keep_certified(state, tally, certified);
            }
            solver.solve();
            tally.solves += 1;
            tally.iterations += solver.solution.iterations;
            tally.rows = k;
            if !matches!(
                solver.solution.status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            ) {
                return Self::keep_certified(state, tally, certified);
            }
            let v = nalgebra::DVectorView::from_slice(&solver.solution.x[..nv], nv);
            state.du_try.gemv(1.0, &self.l_inv_t, &v, 0.0);
            let eps = if soft {
                solver.solution.x[nv].max(0.0)
            } else {
                0.0
            };
            state.a_du_work.gemv(1.0, &self.a_du, &state.du_try, 0.0);
            let mut added = false;
            for r in 0..m {
                if state.chosen[r] {
                    continue;
                }
                let widen = if self.soft_rows.contains(&r) {
                    eps
                } else {
                    0.0
                };
                let b = state.b[r];
                if state.a_du_work[r] - widen > b + tol * (1.0 + b.abs()) {
                    state.selected.push(r);
                    state.chosen[r] = true;
                    added = true;
                }
            }
            if !added {
                state.du_seq.copy_from(&state.du_try);
                tally.slack = eps;
                active_rows(
                    &red.solver,
                    state.selected[..k].iter().copied(),
                    soft.then_some(cap),
                    m,
                    &mut state.act,
                );
                self.polish_and_remember(state, tally, m);
                return true;
            }
            if self.config.solver.polish {
                // Predict the rest of the active set: the polish from this result's active
                // rows finds the full QP's optimum when it can; its active rows join the set
                // (the next round then contains every active row, so its result passes the
                // re-check).
                active_rows(
                    &red.solver,
                    state.selected[..k].iter().copied(),
                    soft.then_some(cap),
                    m,
                    &mut state.act,
                );
                if self.polish(state).is_some() {
                    for &r in &state.act {
                        if r < m && !state.chosen[r] {
                            state.selected.push(r);
                            state.chosen[r] = true;
                        }
                    }
                }
            }
        }
        Self::keep_certified(state, tally, certified)
    }

    /// After a failed screened solve: the certified guess, when there was one, is the full
    /// QP's optimum (its moves already in `state.du_seq`); it answers the tick and its active
    /// rows (the first `k` of `state.selected`) are the next tick's guess. `false` without one.
    fn keep_certified(
        state: &mut MpcState,
        tally: &mut QpTally,
        certified: Option<(f64, usize)>,
    ) -> bool {
        let Some((eps, k)) = certified else {
            return false;
        };
        state.warm.clear();
        state.warm.extend_from_slice(&state.selected[..k]);
        tally.slack = eps;
        tally.polished = true;
        tally.certified_fallback = true;
        true
    }

    /// Plant state dimension nx.
    #[must_use]
    pub fn state_dim(&self) -> usize {
        self.nx
    }
    /// Number of inputs nu.
    #[must_use]
    pub fn input_dim(&self) -> usize {
        self.nu
    }
    /// Number of tracked outputs ny.
    #[must_use]
    pub fn output_dim(&self) -> usize {
        self.ny
    }
    /// Number of constrained quantities nz.
    #[must_use]
    pub fn constraint_dim(&self) -> usize {
        self.nz
    }
    /// Number of inequality rows on `ΔU` (without the slack row).
    #[must_use]
    pub fn constraint_rows(&self) -> usize {
        self.a_du.nrows()
    }

    /// The tracked-output prediction matrices `(F, Φ, Γ)` in scaled units (for inspection
    /// and tests; see the module documentation).
    #[must_use]
    pub fn prediction_matrices(&self) -> (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>) {
        (&self.f_y, &self.phi_y, &self.gamma_y)
    }

    /// Sets the previous plant state and the previous input (physical units), as if the
    /// controller had been running: the next tick's `Δxm` is taken against `xm_prev` (with
    /// [`StateIncrement::Measured`]; [`StateIncrement::Model`] forms it from the current state
    /// and `u_prev`) and its moves against `u_prev`. Returns `false` (and changes nothing) on
    /// a length mismatch.
    pub fn initialize(&self, state: &mut MpcState, xm_prev: &[f64], u_prev: &[f64]) -> bool {
        if xm_prev.len() != self.nx || u_prev.len() != self.nu {
            return false;
        }
        state.xm_prev.copy_from_slice(xm_prev);
        for (m, &u) in u_prev.iter().enumerate() {
            state.u_prev_s[m] = u / self.u_scale[m];
        }
        state.initialized = true;
        true
    }

    /// Tells the controller which input was actually applied last tick (physical units), if
    /// the safety gate changed the command. Returns `false` on a length mismatch.
    pub fn set_applied_input(&self, state: &mut MpcState, u: &[f64]) -> bool {
        if u.len() != self.nu {
            return false;
        }
        for (m, &v) in u.iter().enumerate() {
            state.u_prev_s[m] = v / self.u_scale[m];
        }
        true
    }

    fn hold_output(&self, state: &MpcState, path: MpcPath) -> MpcOutput {
        let mut out = MpcOutput {
            path,
            ..MpcOutput::default()
        };
        for m in 0..self.nu {
            // Capacity is MAX_INPUTS ≥ nu (checked at construction): pushes cannot fail.
            let _ = out.u.push(state.u_prev_s[m] * self.u_scale[m]);
            let _ = out.du.push(0.0);
        }
        out
    }
}

impl Controller for Mpc {
    type Config = MpcConfig;
    type State = MpcState;
    type Input = MpcInput;
    type Output = MpcOutput;

    fn config(&self) -> &MpcConfig {
        &self.config
    }

    fn new_state(&self) -> MpcState {
        let na = self.f_y.ncols();
        let m_qp = self.qp_a.m;
        MpcState {
            solver: if m_qp > 0 { self.build_solver() } else { None },
            // Checked at construction: every reduced QP builds.
            reduced: (0..self.reduced_caps.len())
                .filter_map(|i| self.build_reduced(i))
                .collect(),
            selected: Vec::with_capacity(self.a_du.nrows()),
            chosen: vec![false; self.a_du.nrows()],
            du_try: DVector::zeros(self.phi_y.ncols()),
            q_v: vec![0.0; self.qp_p.n],
            act: Vec::with_capacity(self.a_du.nrows() + 1),
            gram: vec![0.0; self.qp_p.n * self.qp_p.n],
            lam: vec![0.0; self.qp_p.n],
            v_work: DVector::zeros(self.phi_y.ncols()),
            aq: DVector::zeros(self.a_du.nrows()),
            warm: Vec::with_capacity(self.a_du.nrows()),
            xm: DVector::zeros(self.nx),
            xm_prev: DVector::zeros(self.nx),
            u_prev_s: DVector::zeros(self.nu),
            x: DVector::zeros(na),
            rs: DVector::zeros(self.f_y.nrows()),
            e: DVector::zeros(self.f_y.nrows()),
            resid: DVector::zeros(self.f_y.nrows()),
            du_seq: DVector::zeros(self.phi_y.ncols()),
            q: vec![0.0; self.qp_p.n],
            b: vec![0.0; m_qp],
            a_du_work: DVector::zeros(self.a_du.nrows()),
            initialized: false,
        }
    }

    #[allow(clippy::too_many_lines)]
    fn step(&self, state: &mut MpcState, input: &MpcInput, _dt: f64) -> MpcOutput {
        let (nx, nu, ny) = (self.nx, self.nu, self.ny);
        if input.state.len() != nx
            || input.setpoint.len() != ny
            || input
                .state
                .iter()
                .chain(input.setpoint.iter())
                .any(|v| !v.is_finite())
        {
            return self.hold_output(state, MpcPath::InvalidInput);
        }
        state.xm.copy_from_slice(&input.state);
        let first = !state.initialized;
        if first {
            // Bumpless first tick: no state increment assumed.
            state.xm_prev.copy_from(&state.xm);
            state.initialized = true;
        }
        // x = [Δxm; Cw·xm], Δxm = xm − xm_prev (Wang's), or against the model's previous
        // state (StateIncrement::Model) once running.
        {
            let mut dx = state.x.rows_mut(0, nx);
            if self.inc_x.nrows() == nx && !first {
                dx.gemv(1.0, &self.inc_x, &state.xm, 0.0);
                dx.gemv(1.0, &self.inc_u, &state.u_prev_s, 1.0);
            } else {
                dx.copy_from(&state.xm);
                dx -= &state.xm_prev;
            }
        }
        state
            .x
            .rows_mut(nx, self.cw.nrows())
            .gemv(1.0, &self.cw, &state.xm, 0.0);
        // Rs (scaled), then e = Rs − F·x − Γ·u_prev.
        let np = self.config.np;
        for i in 0..np {
            for o in 0..ny {
                state.rs[i * ny + o] = input.setpoint[o] / self.y_scale[o];
            }
        }
        state.e.copy_from(&state.rs);
        state.e.gemv(-1.0, &self.f_y, &state.x, 1.0);
        state.e.gemv(-1.0, &self.gamma_y, &state.u_prev_s, 1.0);
        // Unconstrained optimum.
        state.du_seq.gemv(1.0, &self.gain, &state.e, 0.0);

        let m = self.a_du.nrows();
        let mut path = if m == 0 {
            MpcPath::Unconstrained
        } else {
            MpcPath::UnconstrainedFeasible
        };
        let mut tally = QpTally::default();
        if m > 0 {
            // b = b0 + Bu·u_prev + Bx·x
            {
                let mut b = nalgebra::DVectorViewMut::from_slice(&mut state.b[..m], m);
                b.copy_from(&self.b0);
                b.gemv(1.0, &self.b_u, &state.u_prev_s, 1.0);
                b.gemv(1.0, &self.b_x, &state.x, 1.0);
            }
            state.a_du_work.gemv(1.0, &self.a_du, &state.du_seq, 0.0);
            let feasible = state
                .a_du_work
                .iter()
                .zip(state.b.iter())
                .all(|(ax, b)| *ax <= b + 1e-9 * (1.0 + b.abs()));
            if !(feasible && self.config.solver.skip_solver_when_feasible) {
                path = MpcPath::Fallback;
                let nv = self.phi_y.ncols();
                {
                    let mut q = nalgebra::DVectorViewMut::from_slice(&mut state.q[..nv], nv);
                    q.gemv(-1.0, &self.phit_q, &state.e, 0.0);
                }
                if let Some(w) = self.config.soft_constraint_weight.filter(|_| self.soft()) {
                    state.q[nv] = w;
                    state.b[m] = 0.0;
                }
                if self.config.solver.screening || self.config.solver.polish {
                    // The linear term in `v = Lᵀ·ΔU`.
                    let mut qv = nalgebra::DVectorViewMut::from_slice(&mut state.q_v[..nv], nv);
                    qv.gemv(-1.0, &self.q_v_map, &state.e, 0.0);
                    if self.soft() {
                        state.q_v[nv] = state.q[nv];
                    }
                    if self.config.solver.polish {
                        let qv = nalgebra::DVectorView::from_slice(&state.q_v[..nv], nv);
                        state.aq.gemv_tr(1.0, &self.a_v_t, &qv, 0.0);
                    }
                }
                let screened = !feasible
                    && !state.reduced.is_empty()
                    && self.solve_screened(state, &mut tally);
                if tally.certified_fallback {
                    path = MpcPath::Certified;
                } else if screened || self.solve_full(state, &mut tally) {
                    path = MpcPath::Solver;
                }
            }
        }
        let QpTally {
            iterations,
            solves,
            rows: qp_rows,
            slack,
            polished,
            ..
        } = tally;

        // Cost of the chosen sequence: J = (e − Φ·ΔU)ᵀQ(e − Φ·ΔU) + ru·ΔUᵀΔU.
        state.resid.copy_from(&state.e);
        state.resid.gemv(-1.0, &self.phi_y, &state.du_seq, 1.0);
        let cost = self.config.qy * state.resid.norm_squared()
            + self.config.ru * state.du_seq.norm_squared();

        let mut out = MpcOutput {
            cost,
            slack,
            path,
            iterations,
            solves,
            qp_rows,
            polished,
            ..MpcOutput::default()
        };
        for k in 0..nu {
            // Final guard (and the whole fallback): clip Δu and u to their bounds.
            let du = state.du_seq[k].clamp(self.du_min_s[k], self.du_max_s[k]);
            let u = (state.u_prev_s[k] + du).clamp(self.u_min_s[k], self.u_max_s[k]);
            let du = u - state.u_prev_s[k];
            state.u_prev_s[k] = u;
            // Capacity is MAX_INPUTS ≥ nu (checked at construction): pushes cannot fail.
            let _ = out.u.push(u * self.u_scale[k]);
            let _ = out.du.push(du * self.u_scale[k]);
        }
        state.xm_prev.copy_from(&state.xm);
        out
    }

    fn reset(&self, state: &mut MpcState) {
        state.xm_prev.fill(0.0);
        state.u_prev_s.fill(0.0);
        state.du_seq.fill(0.0);
        state.x.fill(0.0);
        state.warm.clear();
        state.initialized = false;
    }
}

/// Zero-order-hold discretisation of `ẋ = a·x + b·u` with sample time `dt`:
/// `Ad = e^(a·dt)`, `Bd = ∫₀^dt e^(a·τ) dτ · b`, from the exponential of the block matrix
/// `[[a, b], [0, 0]]·dt`. Returns `None` on inconsistent dimensions or a bad `dt`.
#[must_use]
pub fn discretize_zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt: f64,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n || !finite_pos(dt) {
        return None;
    }
    let mut blk = DMatrix::zeros(n + m, n + m);
    blk.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    blk.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = blk.exp();
    Some((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// A tracked output added to a suspension MPC's body accelerations (not in seed 002, whose
/// acceleration alone has no term that brings the body back: with the Δu formulation's
/// integral action on the acceleration the body keeps whatever velocity it has, drifts, and
/// the wheel takes the road until the travel bound stops it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExtraOutput {
    /// Suspension travel (per corner), setpoint 0.
    Travel,
    /// Body velocity (quarter car: `żs`; full car: heave, pitch and roll rates), setpoint 0 —
    /// the skyhook's quantity.
    BodyVelocity,
}

/// Seed 002's quarter-car plant for the MPC, sampled by zero-order hold at `dt`: state
/// `xm = [zs − zu, żs, zu − zr, żu]` ([`QuarterCar::state_space_seed002`]), input the actuator
/// force `Fc` (the road velocity is an unmeasured disturbance), tracked outputs the body
/// acceleration `z̈s` with its direct feedthrough from `Fc`, then each of `extra` (one row
/// each); the constrained quantity is the suspension travel `zs − zu`.
///
/// # Errors
/// [`MpcConfigError::SampleTime`] for a bad `dt`, [`MpcConfigError::Vehicle`] for the passive
/// variant (no actuator).
pub fn quarter_car_model(
    car: &QuarterCar,
    dt: f64,
    extra: &[ExtraOutput],
) -> Result<(LtiModel, LinearOutput), MpcConfigError> {
    if car.is_passive() {
        return Err(MpcConfigError::Vehicle);
    }
    let ss = car.state_space_seed002();
    let a = DMatrix::from_fn(4, 4, |i, j| ss.a[(i, j)]);
    let b = DMatrix::from_fn(4, 1, |i, _| ss.b[(i, 1)]);
    let (ad, bd) = discretize_zoh(&a, &b, dt).ok_or(MpcConfigError::SampleTime)?;
    let ny = 1 + extra.len();
    let mut c = DMatrix::zeros(ny, 4);
    let mut d = DMatrix::zeros(ny, 1);
    for j in 0..4 {
        c[(0, j)] = ss.c[(0, j)];
    }
    d[(0, 0)] = ss.d[(0, 1)];
    for (r, e) in extra.iter().enumerate() {
        let col = match e {
            ExtraOutput::Travel => 0,
            ExtraOutput::BodyVelocity => 1,
        };
        c[(1 + r, col)] = 1.0;
    }
    let model = LtiModel {
        a: ad,
        b: bd,
        c,
        d: Some(d),
    };
    let travel = LinearOutput {
        c: DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]),
        d: None,
    };
    Ok((model, travel))
}

/// Seed 002's method on seed 001's 7-DOF full car: the linearisation
/// [`FullCar::state_space`] (cubic spring terms vanish at static equilibrium, each
/// piecewise damper replaced by the mean of its two rates), sampled by zero-order hold at
/// `dt`. State: the 14-state layout of `plant::models::full`; inputs: the four corner forces
/// (FL, FR, RL, RR; the road is an unmeasured disturbance); tracked outputs: heave, pitch and
/// roll accelerations `[z̈g, θ̈, φ̈]` (with feedthrough from the forces), then each of `extra`
/// (travel: four rows, FL FR RL RR; body velocity: three rows, heave, pitch, roll rate);
/// constrained quantities: the four suspension travels.
///
/// # Errors
/// [`MpcConfigError::SampleTime`] for a bad `dt`, [`MpcConfigError::Vehicle`] for invalid
/// vehicle parameters.
pub fn full_car_model(
    params: &FullCarParams,
    dt: f64,
    extra: &[ExtraOutput],
) -> Result<(LtiModel, LinearOutput), MpcConfigError> {
    let car = FullCar::new(params).map_err(|_| MpcConfigError::Vehicle)?;
    let ss = car.state_space();
    let n = fullcar::N;
    let a = DMatrix::from_fn(n, n, |i, j| ss.a[(i, j)]);
    let b = DMatrix::from_fn(n, 4, |i, j| ss.b[(i, U_FORCE[j])]);
    let (ad, bd) = discretize_zoh(&a, &b, dt).ok_or(MpcConfigError::SampleTime)?;
    // Rows: (C row, D row) pairs, from the state-space outputs or unit rows on states.
    let mut c_rows: Vec<Vec<f64>> = Vec::new();
    let mut d_rows: Vec<Vec<f64>> = Vec::new();
    let push_ss = |row: usize, c_rows: &mut Vec<Vec<f64>>, d_rows: &mut Vec<Vec<f64>>| {
        c_rows.push((0..n).map(|j| ss.c[(row, j)]).collect());
        d_rows.push((0..4).map(|j| ss.d[(row, U_FORCE[j])]).collect());
    };
    for r in Y_ACCEL {
        push_ss(r, &mut c_rows, &mut d_rows);
    }
    for e in extra {
        match e {
            ExtraOutput::Travel => {
                for r in Y_DEFLECTION {
                    push_ss(r, &mut c_rows, &mut d_rows);
                }
            }
            ExtraOutput::BodyVelocity => {
                for s in [fullcar::VZG, fullcar::VPITCH, fullcar::VROLL] {
                    c_rows.push((0..n).map(|j| f64::from(u8::from(j == s))).collect());
                    d_rows.push(vec![0.0; 4]);
                }
            }
        }
    }
    let ny = c_rows.len();
    let model = LtiModel {
        a: ad,
        b: bd,
        c: DMatrix::from_fn(ny, n, |i, j| c_rows[i][j]),
        d: Some(DMatrix::from_fn(ny, 4, |i, j| d_rows[i][j])),
    };
    let travel = LinearOutput {
        c: DMatrix::from_fn(4, n, |i, j| ss.c[(Y_DEFLECTION[i], j)]),
        d: None,
    };
    Ok((model, travel))
}
