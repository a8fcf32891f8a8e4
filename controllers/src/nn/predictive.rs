//! Receding-horizon optimiser of seed 000's NN-predictive controller (eqs 24–27, Table 1a).
//!
//! Each sample `k` it minimises, over the control moves `u(k), …, u(k+Nu−1)` (held at
//! `u(k+Nu−1)` beyond the control horizon),
//!
//! `J = Σ_{τ=N1..N2} (ŷ(k+τ) − r)² + ρ·Σ_{τ=1..Nu} (u(k+τ−1) − u(k+τ−2))²`,
//! subject to `u_min ≤ u ≤ u_max`,
//!
//! where `ŷ` is the model's recursive (parallel) prediction from the measured past outputs
//! and the applied past inputs, and `r` is the reference held over the horizon (the desired
//! track of the supervisor at time `k`). Table 1a: `N2` 90, `Nu` 20, `ρ` 0.009, search
//! parameter `α` 0.021, backtracking line search (`csrchbac`), 10 iterations per sample.
//!
//! # Scaling (documented choice)
//!
//! `J` is evaluated on the model's scaled signals (`y` and `u` mapped to `[−1, 1]` by the
//! network's ranges, as a `mapminmax`-processed network sees them), so both terms are
//! dimensionless and the seed's ρ applies as written. The reported costs are in these units.
//!
//! # Iteration
//!
//! `J` is a sum of squares, so each iteration takes the Gauss–Newton direction
//! `p = −(SᵀS + ρ·DᵀD)⁻¹·(Sᵀe + ρ·DᵀΔu)` (`S = ∂ŷ/∂u` over the horizon, by forward
//! sensitivities through the recursion; `D` the difference operator), with the moves at an
//! active bound held (projected Newton, Bertsekas 1982). The step is then searched by
//! backtracking along the projected path `u(t) = P(u + t·p)`, `t = 1, β, β², …`, accepted
//! by the Armijo rule `J(u(t)) ≤ J(u) + α·∇Jᵀ(u(t) − u)` with the seed's α as the
//! sufficient-decrease parameter (the role `alpha` has in `srchbac`). If no trial passes,
//! the diagonally scaled gradient is searched the same way; if that fails too the plan is
//! stationary and the iterations stop. At most `iterations` accepted steps per sample (fewer
//! once a step gains less than `tolerance` of `J`); the previous plan, shifted by one sample,
//! is the starting point.
//!
//! The measurement and the reference are clipped to the model's output range before use (a
//! network extrapolates arbitrarily outside the data it was identified on).
//!
//! `step` allocates nothing: every buffer is sized in [`NnpcState`] from the configuration.

use serde::{Deserialize, Serialize};

use super::narx::{Narx, Range};
use crate::{Controller, dt_ok};

/// A one-step-ahead predictor the optimiser can roll out: `ŷ(k+1) = f(φ)` in scaled units,
/// `φ = [y(k), …, y(k−n_y+1), u(k), …, u(k−n_u+1)]`.
pub trait OneStepModel {
    /// `n_y`.
    fn output_delays(&self) -> usize;
    /// `n_u`.
    fn input_delays(&self) -> usize;
    /// Scaling of the input.
    fn input_range(&self) -> Range;
    /// Scaling of the output.
    fn output_range(&self) -> Range;
    /// `f(φ)`.
    fn predict(&self, phi: &[f64]) -> f64;
    /// `f(φ)` and `∂f/∂φ` into `grad` (length `n_y + n_u`).
    fn predict_gradient(&self, phi: &[f64], grad: &mut [f64]) -> f64;
}

impl OneStepModel for Narx {
    fn output_delays(&self) -> usize {
        Narx::output_delays(self)
    }
    fn input_delays(&self) -> usize {
        Narx::input_delays(self)
    }
    fn input_range(&self) -> Range {
        Narx::input_range(self)
    }
    fn output_range(&self) -> Range {
        Narx::output_range(self)
    }
    fn predict(&self, phi: &[f64]) -> f64 {
        self.forward(phi)
    }
    fn predict_gradient(&self, phi: &[f64], grad: &mut [f64]) -> f64 {
        self.forward_input_gradient(phi, grad)
    }
}

/// Longest cost horizon accepted.
pub const MAX_COST_HORIZON: usize = 2000;
/// Longest control horizon accepted.
pub const MAX_CONTROL_HORIZON: usize = 200;

fn one() -> usize {
    1
}
fn default_backtrack_factor() -> f64 {
    0.5
}
fn default_max_backtracks() -> usize {
    10
}
fn default_tolerance() -> f64 {
    1e-4
}

/// Configuration of the optimiser (Table 1a).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NnpcConfig {
    /// `N1`, first predicted sample in the cost (MATLAB's default 1).
    #[serde(default = "one")]
    pub cost_horizon_start: usize,
    /// `N2`, cost horizon (seed 000: 90).
    pub cost_horizon: usize,
    /// `Nu`, control horizon (seed 000: 20).
    pub control_horizon: usize,
    /// `ρ`, control weighting on scaled moves (seed 000: 0.009).
    pub control_weight: f64,
    /// `α`, Armijo sufficient-decrease parameter of the backtracking search (seed 000: 0.021).
    pub search_parameter: f64,
    /// Accepted iterations per sample, at most (seed 000: 10).
    pub iterations: usize,
    /// `β`, step contraction per backtrack, in (0, 1).
    #[serde(default = "default_backtrack_factor")]
    pub backtrack_factor: f64,
    /// Trials per line search, at most.
    #[serde(default = "default_max_backtracks")]
    pub max_backtracks: usize,
    /// The iterations stop early once an accepted step lowers `J` by less than this share
    /// of `J` (0: always run `iterations`).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Lower bound of the command, physical units.
    pub u_min: f64,
    /// Upper bound of the command, physical units.
    pub u_max: f64,
}

/// An optimiser configuration error, naming the parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NnpcConfigError {
    /// `cost_horizon_start`.
    #[error("nnpc.cost_horizon_start: must be in 1..=cost_horizon")]
    CostHorizonStart,
    /// `cost_horizon`.
    #[error("nnpc.cost_horizon: must be in 1..={MAX_COST_HORIZON}")]
    CostHorizon,
    /// `control_horizon`.
    #[error("nnpc.control_horizon: must be in 1..=min(cost_horizon, {MAX_CONTROL_HORIZON})")]
    ControlHorizon,
    /// `control_weight`.
    #[error("nnpc.control_weight: must be finite and >= 0")]
    ControlWeight,
    /// `search_parameter`.
    #[error("nnpc.search_parameter: must be in (0, 0.5)")]
    SearchParameter,
    /// `iterations`.
    #[error("nnpc.iterations: must be in 1..=100")]
    Iterations,
    /// `backtrack_factor`.
    #[error("nnpc.backtrack_factor: must be in (0, 1)")]
    BacktrackFactor,
    /// `max_backtracks`.
    #[error("nnpc.max_backtracks: must be in 1..=60")]
    MaxBacktracks,
    /// `u_min`/`u_max`.
    #[error("nnpc.u_min/u_max: must be finite with u_min < u_max")]
    InputBounds,
    /// `tolerance`.
    #[error("nnpc.tolerance: must be in [0, 1)")]
    Tolerance,
}

/// One sample's input.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NnpcInput {
    /// Measured output `y(k)`, physical units.
    pub measurement: f64,
    /// Reference `r` over the horizon, physical units.
    pub reference: f64,
}

/// One sample's output, with its terms.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NnpcOutput {
    /// Command `u(k)` to apply, physical units, within the bounds.
    pub u: f64,
    /// `J` of the warm-started plan before iterating (scaled units).
    pub initial_cost: f64,
    /// `J` of the plan returned.
    pub cost: f64,
    /// Its tracking term `Σ (ŷ − r)²`.
    pub tracking_cost: f64,
    /// Its move term `Σ Δu²` (before `ρ`).
    pub move_cost: f64,
    /// Accepted iterations.
    pub iterations: u32,
    /// Line-search trials evaluated (accepted or not).
    pub trials: u32,
    /// True if the iterations stopped before the limit: no step improved `J`, or the last
    /// one by less than `tolerance`.
    pub converged: bool,
    /// Predicted `ŷ(k+1)`, physical units (the whole track: [`NnpcState::predicted_track`]).
    pub predicted_next: f64,
    /// Predicted `ŷ(k+N2)`, physical units.
    pub predicted_end: f64,
    /// False when the input was not finite: the previous command is held, nothing updated.
    pub valid: bool,
}

/// State: histories, the plan and the optimiser's workspaces (all sized at creation).
#[derive(Debug, Clone, PartialEq)]
pub struct NnpcState {
    /// Scaled measured outputs, `y(k)` first.
    y_hist: Vec<f64>,
    /// Scaled applied inputs, `u(k−1)` first.
    u_hist: Vec<f64>,
    plan: Vec<f64>,
    trial: Vec<f64>,
    dir: Vec<f64>,
    grad: Vec<f64>,
    hess: Vec<f64>,
    /// Scaled predictions of the current rollout, index τ = 0..=N2 (0 unused).
    pred: Vec<f64>,
    /// Sensitivities `∂ŷ(k+τ)/∂u_i`, row τ, Nu columns.
    sens: Vec<f64>,
    /// Predicted track of the returned plan, physical units, τ = 1..=N2.
    track: Vec<f64>,
    phi: Vec<f64>,
    gphi: Vec<f64>,
    free: Vec<bool>,
    diag: Vec<f64>,
    last_u: f64,
    primed: bool,
}

impl NnpcState {
    /// The predicted outputs `ŷ(k+1), …, ŷ(k+N2)` of the last step's plan, physical units.
    #[must_use]
    pub fn predicted_track(&self) -> &[f64] {
        &self.track
    }

    /// The plan `u(k), …, u(k+Nu−1)` of the last step, scaled units.
    #[must_use]
    pub fn plan_scaled(&self) -> &[f64] {
        &self.plan
    }
}

/// The NN-predictive controller over a one-step model `M` (the NARX network by default).
#[derive(Debug, Clone, PartialEq)]
pub struct Nnpc<M = Narx> {
    config: NnpcConfig,
    model: M,
    lo: f64,
    hi: f64,
}

/// Sums of one rollout.
#[derive(Debug, Clone, Copy)]
struct Cost {
    tracking: f64,
    moves: f64,
    total: f64,
}

impl<M: OneStepModel> Nnpc<M> {
    /// Validates the configuration for the model.
    ///
    /// # Errors
    /// The first parameter out of range.
    pub fn new(config: NnpcConfig, model: M) -> Result<Self, NnpcConfigError> {
        use NnpcConfigError as E;
        let c = &config;
        if !(1..=MAX_COST_HORIZON).contains(&c.cost_horizon) {
            return Err(E::CostHorizon);
        }
        if !(1..=c.cost_horizon).contains(&c.cost_horizon_start) {
            return Err(E::CostHorizonStart);
        }
        if !(1..=c.cost_horizon.min(MAX_CONTROL_HORIZON)).contains(&c.control_horizon) {
            return Err(E::ControlHorizon);
        }
        if !(c.control_weight.is_finite() && c.control_weight >= 0.0) {
            return Err(E::ControlWeight);
        }
        if !(c.search_parameter > 0.0 && c.search_parameter < 0.5) {
            return Err(E::SearchParameter);
        }
        if !(1..=100).contains(&c.iterations) {
            return Err(E::Iterations);
        }
        if !(c.backtrack_factor > 0.0 && c.backtrack_factor < 1.0) {
            return Err(E::BacktrackFactor);
        }
        if !(1..=60).contains(&c.max_backtracks) {
            return Err(E::MaxBacktracks);
        }
        if !(c.u_min.is_finite() && c.u_max.is_finite() && c.u_min < c.u_max) {
            return Err(E::InputBounds);
        }
        if !(c.tolerance >= 0.0 && c.tolerance < 1.0) {
            return Err(E::Tolerance);
        }
        let r = model.input_range();
        Ok(Self {
            config,
            lo: r.scale(c.u_min),
            hi: r.scale(c.u_max),
            model,
        })
    }

    /// The model.
    #[must_use]
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Rolls the model out over the horizon for `plan`, writing `pred` (and `sens` if given);
    /// returns the cost. Free function over disjoint buffers of the state.
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    fn rollout(
        &self,
        y_hist: &[f64],
        u_hist: &[f64],
        plan: &[f64],
        r: f64,
        pred: &mut [f64],
        mut sens: Option<&mut [f64]>,
        phi: &mut [f64],
        gphi: &mut [f64],
    ) -> Cost {
        let c = &self.config;
        let (ny, nd) = (self.model.output_delays(), self.model.input_delays());
        let nu = c.control_horizon;
        let mut tracking = 0.0;
        for tau in 1..=c.cost_horizon {
            // Regressor of the prediction ŷ(k+τ): outputs at k+τ−1−l, inputs at k+τ−1−l.
            for l in 0..ny {
                let m = tau as isize - 1 - l as isize;
                phi[l] = if m >= 1 {
                    pred[m as usize]
                } else {
                    y_hist[(-m) as usize]
                };
            }
            for l in 0..nd {
                let m = tau as isize - 1 - l as isize;
                phi[ny + l] = if m >= 0 {
                    plan[(m as usize).min(nu - 1)]
                } else {
                    u_hist[(-m - 1) as usize]
                };
            }
            let y = if let Some(s) = sens.as_deref_mut() {
                let y = self.model.predict_gradient(phi, gphi);
                let (done, rest) = s.split_at_mut(tau * nu);
                let row = &mut rest[..nu];
                row.fill(0.0);
                for l in 0..ny {
                    let m = tau as isize - 1 - l as isize;
                    if m >= 1 {
                        let g = gphi[l];
                        let prev = &done[m as usize * nu..(m as usize + 1) * nu];
                        for (x, p) in row.iter_mut().zip(prev) {
                            *x += g * p;
                        }
                    }
                }
                for l in 0..nd {
                    let m = tau as isize - 1 - l as isize;
                    if m >= 0 {
                        row[(m as usize).min(nu - 1)] += gphi[ny + l];
                    }
                }
                y
            } else {
                self.model.predict(phi)
            };
            pred[tau] = y;
            if tau >= c.cost_horizon_start {
                tracking += (y - r) * (y - r);
            }
        }
        let mut moves = 0.0;
        let mut prev = u_hist[0];
        for &u in plan {
            moves += (u - prev) * (u - prev);
            prev = u;
        }
        Cost {
            tracking,
            moves,
            total: tracking + c.control_weight * moves,
        }
    }

    /// Half the gradient, `Sᵀe + ρ·DᵀΔu`, and the Gauss–Newton matrix `SᵀS + ρ·DᵀD`.
    fn gauss_newton(&self, st: &mut NnpcState, r: f64) {
        let c = &self.config;
        let nu = c.control_horizon;
        st.grad.fill(0.0);
        st.hess.fill(0.0);
        for tau in c.cost_horizon_start..=c.cost_horizon {
            let e = st.pred[tau] - r;
            let row = &st.sens[tau * nu..(tau + 1) * nu];
            for i in 0..nu {
                let si = row[i];
                if si == 0.0 {
                    continue;
                }
                st.grad[i] += e * si;
                let h = &mut st.hess[i * nu..(i + 1) * nu];
                for j in i..nu {
                    h[j] += si * row[j];
                }
            }
        }
        let rho = c.control_weight;
        let mut prev = st.u_hist[0];
        for i in 0..nu {
            let d = st.plan[i] - prev;
            st.grad[i] += rho * d;
            if i > 0 {
                st.grad[i - 1] -= rho * d;
                st.hess[(i - 1) * nu + i] -= rho;
                st.hess[(i - 1) * nu + i - 1] += rho;
            }
            st.hess[i * nu + i] += rho;
            prev = st.plan[i];
        }
        // Mirror the upper triangle.
        for i in 0..nu {
            for j in 0..i {
                st.hess[i * nu + j] = st.hess[j * nu + i];
            }
        }
    }

    /// Searches along `dir` from `plan` (projected); on success `trial` holds the accepted
    /// plan and `pred` its rollout. Returns the accepted cost and the trials used.
    fn line_search(&self, st: &mut NnpcState, r: f64, cost: f64) -> (Option<Cost>, u32) {
        let c = &self.config;
        let mut t = 1.0;
        let mut trials = 0;
        for _ in 0..c.max_backtracks {
            trials += 1;
            let mut decrease = 0.0;
            let mut moved = 0.0_f64;
            for i in 0..c.control_horizon {
                let u = (st.plan[i] + t * st.dir[i]).clamp(self.lo, self.hi);
                st.trial[i] = u;
                let du = u - st.plan[i];
                decrease += 2.0 * st.grad[i] * du;
                moved = moved.max(du.abs());
            }
            if moved < 1e-12 || decrease >= 0.0 {
                return (None, trials);
            }
            let new = self.rollout(
                &st.y_hist,
                &st.u_hist,
                &st.trial,
                r,
                &mut st.pred,
                None,
                &mut st.phi,
                &mut st.gphi,
            );
            if new.total <= cost + c.search_parameter * decrease {
                return (Some(new), trials);
            }
            t *= c.backtrack_factor;
        }
        (None, trials)
    }

    fn to_track(&self, st: &mut NnpcState) {
        let yr = self.model.output_range();
        for (tr, p) in st.track.iter_mut().zip(&st.pred[1..]) {
            *tr = yr.unscale(*p);
        }
    }
}

/// Solves `H·x = b` in place (`b` becomes `x`) for symmetric `H` (n × n, overwritten by its
/// Cholesky factor), adding `λ·I` as needed for positive definiteness; `diag` (length n) is
/// workspace. False if it fails (then `b` is unchanged).
fn cholesky_solve(h: &mut [f64], b: &mut [f64], diag: &mut [f64], n: usize) -> bool {
    for i in 0..n {
        diag[i] = h[i * n + i];
    }
    let scale = diag.iter().map(|d| d.abs()).fold(0.0, f64::max);
    let mut lambda = 1e-12 * scale.max(1e-300);
    for _ in 0..8 {
        if cholesky_in_place(h, n, lambda) {
            // Forward then back substitution with L (lower triangle of h).
            for i in 0..n {
                let mut s = b[i];
                for k in 0..i {
                    s -= h[i * n + k] * b[k];
                }
                b[i] = s / h[i * n + i];
            }
            for i in (0..n).rev() {
                let mut s = b[i];
                for k in i + 1..n {
                    s -= h[k * n + i] * b[k];
                }
                b[i] = s / h[i * n + i];
            }
            return b.iter().all(|x| x.is_finite());
        }
        // Restore the symmetric matrix from its (untouched) upper triangle.
        for i in 0..n {
            for j in 0..i {
                h[i * n + j] = h[j * n + i];
            }
        }
        for i in 0..n {
            h[i * n + i] = diag[i];
        }
        lambda = (lambda * 1e3).max(1e-9 * scale.max(1e-12));
    }
    false
}

/// Lower Cholesky factor of `h + λI` written into the lower triangle (diagonal included);
/// the strict upper triangle is left unchanged. False if not positive definite.
fn cholesky_in_place(h: &mut [f64], n: usize, lambda: f64) -> bool {
    for j in 0..n {
        let mut d = h[j * n + j] + lambda;
        for k in 0..j {
            d -= h[j * n + k] * h[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        h[j * n + j] = d;
        for i in j + 1..n {
            // h[i][j] currently holds the symmetric value (mirrored from the upper triangle).
            let mut s = h[j * n + i];
            for k in 0..j {
                s -= h[i * n + k] * h[j * n + k];
            }
            h[i * n + j] = s / d;
        }
    }
    true
}

impl<M: OneStepModel> Controller for Nnpc<M> {
    type Config = NnpcConfig;
    type State = NnpcState;
    type Input = NnpcInput;
    type Output = NnpcOutput;

    fn config(&self) -> &NnpcConfig {
        &self.config
    }

    fn new_state(&self) -> NnpcState {
        let c = &self.config;
        let nu = c.control_horizon;
        let (ny, nd) = (self.model.output_delays(), self.model.input_delays());
        NnpcState {
            y_hist: vec![0.0; ny],
            u_hist: vec![0.0; nd],
            plan: vec![0.0; nu],
            trial: vec![0.0; nu],
            dir: vec![0.0; nu],
            grad: vec![0.0; nu],
            hess: vec![0.0; nu * nu],
            pred: vec![0.0; c.cost_horizon + 1],
            sens: vec![0.0; (c.cost_horizon + 1) * nu],
            track: vec![0.0; c.cost_horizon],
            phi: vec![0.0; ny + nd],
            gphi: vec![0.0; ny + nd],
            free: vec![true; nu],
            diag: vec![0.0; nu],
            last_u: 0.0_f64.clamp(c.u_min, c.u_max),
            primed: false,
        }
    }

    /// One sample of the model's period. `dt` only gates the update (non-finite or
    /// non-positive: the previous command is held and nothing shifts); the model is
    /// discrete, so the caller runs this once per model sample period.
    fn step(&self, st: &mut NnpcState, input: &NnpcInput, dt: f64) -> NnpcOutput {
        let c = &self.config;
        let nu = c.control_horizon;
        if !(dt_ok(dt) && input.measurement.is_finite() && input.reference.is_finite()) {
            return NnpcOutput {
                u: st.last_u,
                ..NnpcOutput::default()
            };
        }
        let yr = self.model.output_range();
        let ur = self.model.input_range();
        // Outside the identified range a network extrapolates arbitrarily: measurement and
        // reference are clipped to it.
        let y = yr.scale(input.measurement).clamp(-1.0, 1.0);
        let r = yr.scale(input.reference).clamp(-1.0, 1.0);
        if st.primed {
            let n = st.y_hist.len();
            st.y_hist.copy_within(..n - 1, 1);
            st.y_hist[0] = y;
            // Warm start: the previous plan shifted by one sample.
            st.plan.copy_within(1.., 0);
        } else {
            st.y_hist.fill(y);
            let u0 = ur.scale(st.last_u).clamp(self.lo, self.hi);
            st.u_hist.fill(u0);
            st.plan.fill(u0);
            st.primed = true;
        }
        for u in &mut st.plan {
            *u = u.clamp(self.lo, self.hi);
        }

        let mut cost = self.rollout(
            &st.y_hist,
            &st.u_hist,
            &st.plan,
            r,
            &mut st.pred,
            Some(&mut st.sens),
            &mut st.phi,
            &mut st.gphi,
        );
        let initial_cost = cost.total;
        self.to_track(st);
        let mut iterations: u32 = 0;
        let mut trials = 0;
        let mut converged = false;
        let mut have_sens = true;
        while (iterations as usize) < c.iterations {
            if !have_sens {
                cost = self.rollout(
                    &st.y_hist,
                    &st.u_hist,
                    &st.plan,
                    r,
                    &mut st.pred,
                    Some(&mut st.sens),
                    &mut st.phi,
                    &mut st.gphi,
                );
            }
            self.gauss_newton(st, r);
            // Moves at a bound with the gradient pushing outwards are held (active set).
            let eps = 1e-12 * (self.hi - self.lo);
            for i in 0..nu {
                let at_lo = st.plan[i] <= self.lo + eps && st.grad[i] > 0.0;
                let at_hi = st.plan[i] >= self.hi - eps && st.grad[i] < 0.0;
                st.free[i] = !(at_lo || at_hi);
            }
            for i in 0..nu {
                st.dir[i] = if st.free[i] { -st.grad[i] } else { 0.0 };
                if !st.free[i] {
                    for j in 0..nu {
                        st.hess[i * nu + j] = 0.0;
                        st.hess[j * nu + i] = 0.0;
                    }
                    st.hess[i * nu + i] = 1.0;
                }
            }
            let (mut found, n) = if cholesky_solve(&mut st.hess, &mut st.dir, &mut st.diag, nu) {
                self.line_search(st, r, cost.total)
            } else {
                (None, 0)
            };
            trials += n;
            if found.is_none() {
                // Fallback: the gradient scaled by the diagonal of the Gauss–Newton matrix.
                for i in 0..nu {
                    let mut d = 2.0 * c.control_weight;
                    for tau in c.cost_horizon_start..=c.cost_horizon {
                        let s = st.sens[tau * nu + i];
                        d += s * s;
                    }
                    st.dir[i] = if st.free[i] {
                        -st.grad[i] / d.max(1e-12)
                    } else {
                        0.0
                    };
                }
                let (f, n) = self.line_search(st, r, cost.total);
                trials += n;
                found = f;
            }
            match found {
                Some(new) => {
                    std::mem::swap(&mut st.plan, &mut st.trial);
                    let small = cost.total - new.total <= c.tolerance * cost.total;
                    cost = new;
                    self.to_track(st);
                    iterations += 1;
                    have_sens = false;
                    if small {
                        converged = true;
                        break;
                    }
                }
                None => {
                    converged = true;
                    break;
                }
            }
        }
        let u_s = st.plan[0];
        let n = st.u_hist.len();
        st.u_hist.copy_within(..n - 1, 1);
        st.u_hist[0] = u_s;
        let u = ur.unscale(u_s).clamp(c.u_min, c.u_max);
        st.last_u = u;
        NnpcOutput {
            u,
            initial_cost,
            cost: cost.total,
            tracking_cost: cost.tracking,
            move_cost: cost.moves,
            iterations,
            trials,
            converged,
            predicted_next: st.track[0],
            predicted_end: st.track[c.cost_horizon - 1],
            valid: true,
        }
    }

    fn reset(&self, st: &mut NnpcState) {
        st.primed = false;
        st.last_u = 0.0_f64.clamp(self.config.u_min, self.config.u_max);
        st.plan.fill(0.0);
        st.track.fill(0.0);
    }
}
