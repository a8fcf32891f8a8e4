//! Levenberg–Marquardt training of the NARX network (seed 000, eqs 20–23: identification from
//! `N` input/output samples by minimising `G_N = 1/(2N)·Σ (y − ŷ(θ))²`, MATLAB's `trainlm`).
//!
//! Series-parallel (one-step-ahead) training: each sample's regressor holds the measured past
//! outputs and inputs, the target is the next measured output. Per epoch, with the Jacobian
//! `J = ∂ŷ/∂θ` over the training rows and residuals `e = ŷ − y`:
//! `δ = −(JᵀJ + μ·I)⁻¹·Jᵀe`; the step is kept if it lowers the training error (then
//! `μ ← μ·μ_dec`), else `μ ← μ·μ_inc` and it is retried.
//!
//! Optionally (`prediction_steps` H > 1, a documented addition: the optimiser uses the model
//! over 90 steps, and one-step training at a 10 ms period mostly learns persistence) the
//! one-step weights are refined by the same LM on the H-step recursive prediction error over
//! windows of H samples, own predictions fed back; the Jacobian then runs through the
//! recursion, `dŷ_j/dθ = ∂f/∂θ + Σ_l ∂f/∂y_l·dŷ_(j−1−l)/dθ`.
//!
//! Stop rules (`trainlm`'s): the epoch limit, the error goal, the gradient norm below
//! `min_gradient`, `μ` above `mu_max`, or the validation error not improving for
//! `max_validation_failures` epochs in a row (early stopping: the weights of the best
//! validation epoch are returned).
//!
//! Data split (documented choice): the validation set is the last `validation_fraction` of
//! the windows in time order (a contiguous block, not a random draw, so validation is an
//! honest out-of-sample test of a time series). Errors are normalised MSE: MSE of the scaled
//! H-step predictions divided by the variance of that set's scaled targets (1 = no better
//! than predicting the mean).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::narx::{MAX_DELAYS, MAX_HIDDEN, Narx, NarxError, Range};

/// SplitMix64: a small deterministic generator for weight initialisation and excitation
/// signals (reproducible from a seed; not for cryptography).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// From a seed.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let x = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        x
    }

    /// Uniform in `[a, b)`.
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
}

fn d_hidden() -> usize {
    9
}
fn d_delays() -> usize {
    7
}
fn d_epochs() -> usize {
    1000
}
fn d_mu() -> f64 {
    1e-3
}
fn d_mu_dec() -> f64 {
    0.1
}
fn d_mu_inc() -> f64 {
    10.0
}
fn d_mu_max() -> f64 {
    1e10
}
fn d_min_grad() -> f64 {
    1e-7
}
fn d_max_fail() -> usize {
    6
}
fn d_val() -> f64 {
    0.2
}
fn d_restarts() -> usize {
    1
}
fn d_steps() -> usize {
    1
}

/// Training configuration (defaults: seed 000 Table 1b and MATLAB's `trainlm`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LmConfig {
    /// Hidden tanh neurons (seed 000: 9).
    #[serde(default = "d_hidden")]
    pub hidden: usize,
    /// Delayed outputs (seed 000: 7).
    #[serde(default = "d_delays")]
    pub output_delays: usize,
    /// Delayed inputs (seed 000: 7).
    #[serde(default = "d_delays")]
    pub input_delays: usize,
    /// Epoch limit (seed 000: 1000).
    #[serde(default = "d_epochs")]
    pub max_epochs: usize,
    /// Initial μ (`trainlm`: 0.001).
    #[serde(default = "d_mu")]
    pub mu_initial: f64,
    /// μ factor after a successful step (`trainlm`: 0.1).
    #[serde(default = "d_mu_dec")]
    pub mu_decrease: f64,
    /// μ factor after a failed step (`trainlm`: 10).
    #[serde(default = "d_mu_inc")]
    pub mu_increase: f64,
    /// Stop when μ exceeds this (`trainlm`: 1e10).
    #[serde(default = "d_mu_max")]
    pub mu_max: f64,
    /// Stop when `‖Jᵀe‖` (scaled units, per training row) falls below this (`trainlm`: 1e-7).
    #[serde(default = "d_min_grad")]
    pub min_gradient: f64,
    /// Stop when the training NMSE falls below this (`trainlm`'s goal 0: never).
    #[serde(default)]
    pub goal_nmse: f64,
    /// Early stopping: consecutive epochs without a better validation error (`trainlm`: 6).
    #[serde(default = "d_max_fail")]
    pub max_validation_failures: usize,
    /// Share of the rows (the last ones) held out for validation, in (0, 0.9].
    #[serde(default = "d_val")]
    pub validation_fraction: f64,
    /// Independent initialisations; the network with the best validation error is kept.
    #[serde(default = "d_restarts")]
    pub restarts: usize,
    /// Seed of the weight initialisation.
    #[serde(default)]
    pub seed: u64,
    /// Prediction steps `H` of the training error: 1 is series-parallel (one-step-ahead,
    /// `trainlm` on a NARX network); `H > 1` continues from the one-step weights on the
    /// `H`-step recursive prediction error (windows of `H` samples, own outputs fed back).
    #[serde(default = "d_steps")]
    pub prediction_steps: usize,
}

impl Default for LmConfig {
    fn default() -> Self {
        Self {
            hidden: d_hidden(),
            output_delays: d_delays(),
            input_delays: d_delays(),
            max_epochs: d_epochs(),
            mu_initial: d_mu(),
            mu_decrease: d_mu_dec(),
            mu_increase: d_mu_inc(),
            mu_max: d_mu_max(),
            min_gradient: d_min_grad(),
            goal_nmse: 0.0,
            max_validation_failures: d_max_fail(),
            validation_fraction: d_val(),
            restarts: d_restarts(),
            seed: 0,
            prediction_steps: d_steps(),
        }
    }
}

/// A training configuration or data error, naming the parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LmError {
    /// `hidden`.
    #[error("training.hidden: must be in 1..={MAX_HIDDEN}")]
    Hidden,
    /// `output_delays`/`input_delays`.
    #[error("training.output_delays/input_delays: must be in 1..={MAX_DELAYS}")]
    Delays,
    /// `max_epochs`.
    #[error("training.max_epochs: must be in 1..=100000")]
    Epochs,
    /// One of the μ parameters.
    #[error(
        "training.mu_*: need mu_initial > 0, 0 < mu_decrease < 1 < mu_increase, mu_max > mu_initial"
    )]
    Mu,
    /// `min_gradient` or `goal_nmse`.
    #[error("training.min_gradient/goal_nmse: must be finite and >= 0")]
    Tolerance,
    /// `max_validation_failures`.
    #[error("training.max_validation_failures: must be >= 1")]
    ValidationFailures,
    /// `validation_fraction`.
    #[error("training.validation_fraction: must be in (0, 0.9]")]
    ValidationFraction,
    /// `restarts`.
    #[error("training.restarts: must be in 1..=100")]
    Restarts,
    /// `prediction_steps`.
    #[error("training.prediction_steps: must be in 1..=500")]
    PredictionSteps,
    /// A sequence's `u` and `y` differ in length, or a value is not finite.
    #[error("training data: u and y must have equal lengths and finite values")]
    Data,
    /// Too few rows for the network (training rows must exceed the parameter count, and the
    /// validation set needs at least 10).
    #[error("training data: too few samples for the network and the validation split")]
    TooFewSamples,
    /// `u` or `y` is constant: nothing to identify (and no range to scale by).
    #[error("training data: u and y must both vary")]
    Constant,
    /// The network could not be built (internal).
    #[error("training: {0}")]
    Network(NarxError),
}

/// One recorded sequence (an episode), physical units, equally sampled.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sequence {
    /// Inputs `u(k)`.
    pub u: Vec<f64>,
    /// Outputs `y(k)`.
    pub y: Vec<f64>,
}

/// Why training stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The epoch limit.
    Epochs,
    /// The training error goal.
    Goal,
    /// The gradient norm.
    MinGradient,
    /// μ above its maximum.
    MuMax,
    /// Early stopping on the validation error.
    Validation,
}

/// A trained network and its errors.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainResult {
    /// The network (best validation epoch).
    pub network: Narx,
    /// NMSE of the `prediction_steps`-ahead predictions on the training windows.
    pub training_nmse: f64,
    /// The same on the validation windows.
    pub validation_nmse: f64,
    /// The same for the persistence predictor `ŷ(k0+j) = y(k0)`, for comparison.
    pub persistence_validation_nmse: f64,
    /// Epochs run (of the kept restart).
    pub epochs: usize,
    /// Why it stopped.
    pub stop: StopReason,
    /// Training rows.
    pub training_rows: usize,
    /// Validation rows.
    pub validation_rows: usize,
}

/// Prediction windows in scaled units: from a start `k0` with measured regressor, the
/// model predicts `H` samples ahead feeding back its own outputs (measured inputs).
#[derive(Debug, Clone, PartialEq)]
struct Windows {
    ny: usize,
    nu: usize,
    h: usize,
    /// Per window, `y(k0), …, y(k0−n_y+1)`.
    y0: Vec<f64>,
    /// Per window, `u(k0−n_u+1), …, u(k0+H−1)`.
    u: Vec<f64>,
    /// Per window, `y(k0+1), …, y(k0+H)`.
    t: Vec<f64>,
}

impl Windows {
    fn build(seqs: &[Sequence], ny: usize, nu: usize, h: usize, ur: Range, yr: Range) -> Self {
        let mut w = Self {
            ny,
            nu,
            h,
            y0: Vec::new(),
            u: Vec::new(),
            t: Vec::new(),
        };
        let d = ny.max(nu);
        for s in seqs {
            let mut k0 = d - 1;
            while k0 + h < s.y.len() {
                w.y0.extend((0..ny).map(|l| yr.scale(s.y[k0 - l])));
                w.u.extend((k0 + 1 - nu..k0 + h).map(|k| ur.scale(s.u[k])));
                w.t.extend((1..=h).map(|j| yr.scale(s.y[k0 + j])));
                k0 += h;
            }
        }
        w
    }

    fn count(&self) -> usize {
        self.t.len() / self.h
    }

    /// Windows `from..to`.
    fn slice(&self, from: usize, to: usize) -> Self {
        let lu = self.nu - 1 + self.h;
        Self {
            ny: self.ny,
            nu: self.nu,
            h: self.h,
            y0: self.y0[from * self.ny..to * self.ny].to_vec(),
            u: self.u[from * lu..to * lu].to_vec(),
            t: self.t[from * self.h..to * self.h].to_vec(),
        }
    }

    /// Regressor of step `j` (predicting `y(k0+1+j)`) of window `i`, given the predictions
    /// `pred[0..j]` of that window.
    fn regressor(&self, i: usize, j: usize, pred: &[f64], phi: &mut [f64]) {
        let lu = self.nu - 1 + self.h;
        for l in 0..self.ny {
            phi[l] = if j > l {
                pred[j - l - 1]
            } else {
                self.y0[i * self.ny + (l - j)]
            };
        }
        for l in 0..self.nu {
            phi[self.ny + l] = self.u[i * lu + (self.nu - 1) + j - l];
        }
    }

    /// Sum of squared prediction errors.
    fn sse(&self, net: &Narx, phi: &mut [f64], pred: &mut [f64]) -> f64 {
        let mut s = 0.0;
        for i in 0..self.count() {
            for j in 0..self.h {
                self.regressor(i, j, pred, phi);
                pred[j] = net.forward(phi);
                let e = pred[j] - self.t[i * self.h + j];
                s += e * e;
            }
        }
        s
    }

    /// Residuals `ŷ − y` and their Jacobian `∂ŷ/∂θ` through the recursion:
    /// `dŷ_j/dθ = ∂f/∂θ + Σ_l ∂f/∂y_l · dŷ_(j−1−l)/dθ` over the fed-back lags.
    fn jacobian(&self, net: &Narx, jac: &mut DMatrix<f64>, e: &mut DVector<f64>) -> f64 {
        let p = net.n_params();
        let n = self.ny + self.nu;
        let mut phi = vec![0.0; n];
        let mut grad = vec![0.0; n];
        let mut pred = vec![0.0; self.h];
        let mut rows = vec![0.0; self.h * p];
        let mut s = 0.0;
        for i in 0..self.count() {
            for j in 0..self.h {
                self.regressor(i, j, &pred, &mut phi);
                let (done, rest) = rows.split_at_mut(j * p);
                let row = &mut rest[..p];
                pred[j] = net.param_and_input_jacobian(&phi, row, &mut grad);
                for l in 0..self.ny.min(j) {
                    let g = grad[l];
                    let prev = &done[(j - l - 1) * p..(j - l) * p];
                    for (x, q) in row.iter_mut().zip(prev) {
                        *x += g * q;
                    }
                }
                let r = i * self.h + j;
                for (k, v) in row.iter().enumerate() {
                    jac[(r, k)] = *v;
                }
                e[r] = pred[j] - self.t[r];
                s += e[r] * e[r];
            }
        }
        s
    }

    /// Sum of squared errors of the persistence predictor `ŷ(k0+j) = y(k0)`.
    fn persistence_sse(&self) -> f64 {
        (0..self.count())
            .map(|i| {
                let y0 = self.y0[i * self.ny];
                self.t[i * self.h..(i + 1) * self.h]
                    .iter()
                    .map(|t| (t - y0) * (t - y0))
                    .sum::<f64>()
            })
            .sum()
    }

    fn variance(&self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let n = self.t.len().max(1) as f64;
        let mean = self.t.iter().sum::<f64>() / n;
        self.t.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n
    }
}

fn range_of(v: impl Iterator<Item = f64>) -> Option<Range> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo.is_finite() && hi.is_finite() && hi > lo).then_some(Range { min: lo, max: hi })
}

fn validate(c: &LmConfig) -> Result<(), LmError> {
    use LmError as E;
    if !(1..=MAX_HIDDEN).contains(&c.hidden) {
        return Err(E::Hidden);
    }
    if !(1..=MAX_DELAYS).contains(&c.output_delays) || !(1..=MAX_DELAYS).contains(&c.input_delays) {
        return Err(E::Delays);
    }
    if !(1..=100_000).contains(&c.max_epochs) {
        return Err(E::Epochs);
    }
    if !(c.mu_initial > 0.0
        && c.mu_decrease > 0.0
        && c.mu_decrease < 1.0
        && c.mu_increase > 1.0
        && c.mu_increase.is_finite()
        && c.mu_max > c.mu_initial
        && c.mu_max.is_finite())
    {
        return Err(E::Mu);
    }
    if !(c.min_gradient.is_finite()
        && c.min_gradient >= 0.0
        && c.goal_nmse.is_finite()
        && c.goal_nmse >= 0.0)
    {
        return Err(E::Tolerance);
    }
    if c.max_validation_failures < 1 {
        return Err(E::ValidationFailures);
    }
    if !(c.validation_fraction > 0.0 && c.validation_fraction <= 0.9) {
        return Err(E::ValidationFraction);
    }
    if !(1..=500).contains(&c.prediction_steps) {
        return Err(E::PredictionSteps);
    }
    if !(1..=100).contains(&c.restarts) {
        return Err(E::Restarts);
    }
    Ok(())
}

/// Trains a NARX network on `seqs` (physical units; scaling from their ranges).
///
/// # Errors
/// A configuration value out of range, or data that cannot train the network.
pub fn train(seqs: &[Sequence], c: &LmConfig) -> Result<TrainResult, LmError> {
    validate(c)?;
    if seqs
        .iter()
        .any(|s| s.u.len() != s.y.len() || s.u.iter().chain(&s.y).any(|x| !x.is_finite()))
    {
        return Err(LmError::Data);
    }
    let u_range =
        range_of(seqs.iter().flat_map(|s| s.u.iter().copied())).ok_or(LmError::Constant)?;
    let y_range =
        range_of(seqs.iter().flat_map(|s| s.y.iter().copied())).ok_or(LmError::Constant)?;
    let (ny, nu) = (c.output_delays, c.input_delays);
    let n = ny + nu;
    let n_params = c.hidden * (n + 2) + 1;
    // Each horizon's windows are cut at the same fraction, so both stages validate on (up to
    // one window) the same final block of the recording.
    let split = |h: usize| -> Result<(Windows, Windows), LmError> {
        let all = Windows::build(seqs, ny, nu, h, u_range, y_range);
        let count = all.count();
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let n_val = ((count as f64) * c.validation_fraction).round() as usize;
        let n_train = count.saturating_sub(n_val);
        if n_val * h < 10 || n_train * h <= n_params {
            return Err(LmError::TooFewSamples);
        }
        Ok((all.slice(0, n_train), all.slice(n_train, count)))
    };
    let (train1, val1) = split(1)?;
    let (train_h, val_h) = split(c.prediction_steps)?;
    #[allow(clippy::cast_precision_loss)]
    let persistence = val_h.persistence_sse() / val_h.t.len() as f64 / val_h.variance().max(1e-300);

    let mut rng = SplitMix64::new(c.seed);
    let mut best: Option<TrainResult> = None;
    let mut phi = vec![0.0; n];
    let mut pred = vec![0.0; c.prediction_steps];
    for _ in 0..c.restarts {
        let theta = initial_weights(&mut rng, c.hidden, n);
        let net = Narx::from_params(ny, nu, c.hidden, u_range, y_range, &theta)
            .map_err(LmError::Network)?;
        // Series-parallel (one-step) training, as `trainlm` on a NARX network; then, for a
        // longer prediction horizon, the same LM on the H-step recursive prediction error.
        let (mut net, mut epochs, mut stop) = lm_run(net, &train1, &val1, c);
        if c.prediction_steps > 1 {
            let (n2, e2, s2) = lm_run(net, &train_h, &val_h, c);
            net = n2;
            epochs += e2;
            stop = s2;
        }
        let nmse = |w: &Windows, phi: &mut [f64], pred: &mut [f64]| {
            #[allow(clippy::cast_precision_loss)]
            let m = w.sse(&net, phi, pred) / w.t.len() as f64;
            m / w.variance().max(1e-300)
        };
        let result = TrainResult {
            training_nmse: nmse(&train_h, &mut phi, &mut pred),
            validation_nmse: nmse(&val_h, &mut phi, &mut pred),
            persistence_validation_nmse: persistence,
            epochs,
            stop,
            training_rows: train_h.t.len(),
            validation_rows: val_h.t.len(),
            network: net,
        };
        if best
            .as_ref()
            .is_none_or(|b| result.validation_nmse < b.validation_nmse)
        {
            best = Some(result);
        }
    }
    best.ok_or(LmError::Restarts)
}

/// Nguyen–Widrow-style initialisation on scaled inputs: hidden weights of norm
/// `0.7·H^(1/n)` per neuron in random directions, biases spread over the active range,
/// small output weights.
fn initial_weights(rng: &mut SplitMix64, hidden: usize, n: usize) -> Vec<f64> {
    #[allow(clippy::cast_precision_loss)]
    let beta = 0.7 * (hidden as f64).powf(1.0 / n as f64);
    let mut t = vec![0.0; hidden * (n + 2) + 1];
    for j in 0..hidden {
        let row = &mut t[j * n..(j + 1) * n];
        for w in row.iter_mut() {
            *w = rng.range(-1.0, 1.0);
        }
        let norm = row.iter().map(|w| w * w).sum::<f64>().sqrt().max(1e-12);
        for w in row.iter_mut() {
            *w *= beta / norm;
        }
        t[hidden * n + j] = beta * rng.range(-1.0, 1.0);
        #[allow(clippy::cast_precision_loss)]
        let v = rng.range(-0.5, 0.5) / (hidden as f64).sqrt();
        t[hidden * (n + 1) + j] = v;
    }
    t
}

/// One LM run from `net`; returns the best-validation network, epochs and stop reason.
fn lm_run(
    mut net: Narx,
    train: &Windows,
    val: &Windows,
    c: &LmConfig,
) -> (Narx, usize, StopReason) {
    let rows = train.t.len();
    let p = net.n_params();
    let n = train.ny + train.nu;
    let var_train = train.variance().max(1e-300);
    let mut jac = DMatrix::<f64>::zeros(rows, p);
    let mut e = DVector::<f64>::zeros(rows);
    let mut phi = vec![0.0; n];
    let mut pred = vec![0.0; train.h];
    let mut mu = c.mu_initial;
    let mut theta: Vec<f64> = net.params().to_vec();
    let mut best_val = f64::INFINITY;
    let mut best_theta = theta.clone();
    let mut fails = 0;
    let mut trial = net.clone();
    let mut stop = StopReason::Epochs;
    let mut epochs = 0;
    for epoch in 0..c.max_epochs {
        epochs = epoch + 1;
        let sse = train.jacobian(&net, &mut jac, &mut e);
        #[allow(clippy::cast_precision_loss)]
        let nmse = sse / rows as f64 / var_train;
        if nmse <= c.goal_nmse {
            stop = StopReason::Goal;
            break;
        }
        let g = jac.tr_mul(&e);
        #[allow(clippy::cast_precision_loss)]
        if g.norm() / (rows as f64) < c.min_gradient {
            stop = StopReason::MinGradient;
            break;
        }
        let h = jac.tr_mul(&jac);
        let mut accepted = false;
        while mu <= c.mu_max {
            let mut a = h.clone();
            for i in 0..p {
                a[(i, i)] += mu;
            }
            if let Some(ch) = a.cholesky() {
                let delta = ch.solve(&g);
                let cand: Vec<f64> = theta.iter().zip(delta.iter()).map(|(a, d)| a - d).collect();
                if trial.set_params(&cand) {
                    let new_sse = train.sse(&trial, &mut phi, &mut pred);
                    if new_sse < sse {
                        theta = cand;
                        net.set_params(&theta);
                        mu *= c.mu_decrease;
                        accepted = true;
                        break;
                    }
                }
            }
            mu *= c.mu_increase;
        }
        if !accepted {
            stop = StopReason::MuMax;
            break;
        }
        let v = val.sse(&net, &mut phi, &mut pred);
        if v < best_val {
            best_val = v;
            best_theta.copy_from_slice(&theta);
            fails = 0;
        } else {
            fails += 1;
            if fails >= c.max_validation_failures {
                stop = StopReason::Validation;
                break;
            }
        }
    }
    if best_val.is_finite() {
        net.set_params(&best_theta);
    }
    (net, epochs, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recursive (multi-step) Jacobian against central differences of the rollout.
    #[test]
    fn multi_step_jacobian_matches_finite_differences() {
        let unit = Range {
            min: -1.0,
            max: 1.0,
        };
        let mut rng = SplitMix64::new(4);
        let (ny, nu, hidden, h) = (3, 2, 4, 6);
        let theta: Vec<f64> = (0..hidden * (ny + nu + 2) + 1)
            .map(|_| rng.range(-0.9, 0.9))
            .collect();
        let net = Narx::from_params(ny, nu, hidden, unit, unit, &theta).unwrap();
        let seq = Sequence {
            u: (0..40).map(|_| rng.range(-1.0, 1.0)).collect(),
            y: (0..40).map(|_| rng.range(-1.0, 1.0)).collect(),
        };
        let w = Windows::build(&[seq], ny, nu, h, unit, unit);
        let rows = w.t.len();
        assert!(w.count() >= 5);
        let p = net.n_params();
        let mut jac = DMatrix::zeros(rows, p);
        let mut e = DVector::zeros(rows);
        w.jacobian(&net, &mut jac, &mut e);
        let residuals = |n: &Narx| {
            let mut phi = vec![0.0; ny + nu];
            let mut pred = vec![0.0; h];
            let mut out = Vec::new();
            for i in 0..w.count() {
                for j in 0..h {
                    w.regressor(i, j, &pred, &mut phi);
                    pred[j] = n.forward(&phi);
                    out.push(pred[j] - w.t[i * h + j]);
                }
            }
            out
        };
        let base = residuals(&net);
        for (r, b) in base.iter().enumerate() {
            assert!((e[r] - b).abs() < 1e-14);
        }
        let step = 1e-6;
        let mut probe = net.clone();
        for k in 0..p {
            let mut t = theta.clone();
            t[k] += step;
            probe.set_params(&t);
            let up = residuals(&probe);
            t[k] -= 2.0 * step;
            probe.set_params(&t);
            let down = residuals(&probe);
            for r in 0..rows {
                let fd = (up[r] - down[r]) / (2.0 * step);
                assert!(
                    (jac[(r, k)] - fd).abs() < 1e-7 * (1.0 + fd.abs()),
                    "row {r} param {k}: {} vs {fd}",
                    jac[(r, k)]
                );
            }
        }
    }
}
