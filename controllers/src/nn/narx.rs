//! NARX network of seed 000 (eqs 18–19, Table 1b): the next suspension deflection from the
//! last `n_y` deflections and the last `n_u` valve commands,
//!
//! `ŷ(k+1) = b2 + Σ_j v_j·tanh(b1_j + Σ_l w_jl·φ_l)`,
//! `φ = [y(k), …, y(k−n_y+1), u(k), …, u(k−n_u+1)]`,
//!
//! one hidden layer of tanh neurons (the seed: 9) and a linear output, 7 delayed outputs and
//! 7 delayed inputs. Both signals are scaled onto `[−1, 1]` by their ranges
//! (`x_s = 2·(x − min)/(max − min) − 1`, MATLAB's `mapminmax`); the network and everything
//! computed with it (training error, predictive cost) work in scaled units.
//!
//! The exogenous input is the valve command: the seed's eq 18 writes it `Z_i` ("input
//! excitation"), but the predictive controller (eqs 24–27) optimises the valve signal `u_d`
//! through this model, so `u_d` is the model's input; the road is an unmeasured disturbance
//! that reaches the model through the measured past deflections.

use serde::{Deserialize, Serialize};

/// A signal range used for scaling, `[min, max]` in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    /// Physical value mapped to −1.
    pub min: f64,
    /// Physical value mapped to +1.
    pub max: f64,
}

impl Range {
    /// Physical → scaled (`[min, max]` → `[−1, 1]`, affine outside).
    #[inline]
    #[must_use]
    pub fn scale(&self, x: f64) -> f64 {
        2.0 * (x - self.min) / (self.max - self.min) - 1.0
    }

    /// Scaled → physical.
    #[inline]
    #[must_use]
    pub fn unscale(&self, s: f64) -> f64 {
        self.min + 0.5 * (s + 1.0) * (self.max - self.min)
    }

    /// Physical units per scaled unit.
    #[inline]
    #[must_use]
    pub fn half_span(&self) -> f64 {
        0.5 * (self.max - self.min)
    }

    fn valid(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.min < self.max
    }
}

/// The weights of a NARX network as stored (JSON via serde), with the scaling of its signals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NarxWeights {
    /// Delayed outputs `n_y` (seed 000: 7).
    pub output_delays: usize,
    /// Delayed inputs `n_u` (seed 000: 7).
    pub input_delays: usize,
    /// Range of the input `u` (valve command) for scaling.
    pub input_range: Range,
    /// Range of the output `y` (deflection, m) for scaling.
    pub output_range: Range,
    /// `w_jl`: one row per hidden neuron, `n_y + n_u` columns (outputs first).
    pub hidden_weights: Vec<Vec<f64>>,
    /// `b1_j`, one per hidden neuron.
    pub hidden_bias: Vec<f64>,
    /// `v_j`, one per hidden neuron.
    pub output_weights: Vec<f64>,
    /// `b2`.
    pub output_bias: f64,
}

/// Why a set of weights is not a usable network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NarxError {
    /// `output_delays` or `input_delays` is 0 or above [`MAX_DELAYS`].
    #[error("narx.output_delays/input_delays: must be in 1..={MAX_DELAYS}")]
    Delays,
    /// No hidden neuron, or more than [`MAX_HIDDEN`].
    #[error("narx.hidden_weights: needs 1..={MAX_HIDDEN} hidden neurons")]
    Hidden,
    /// A row of `hidden_weights` or the bias/output vectors has the wrong length.
    #[error(
        "narx.hidden_weights/hidden_bias/output_weights: lengths must agree (rows of n_y + n_u)"
    )]
    Shape,
    /// A weight is NaN or infinite.
    #[error("narx: every weight must be finite")]
    NonFinite,
    /// `input_range` is not finite with `min < max`.
    #[error("narx.input_range: must be finite with min < max")]
    InputRange,
    /// `output_range` is not finite with `min < max`.
    #[error("narx.output_range: must be finite with min < max")]
    OutputRange,
}

/// Largest number of delays per signal.
pub const MAX_DELAYS: usize = 32;
/// Largest hidden layer.
pub const MAX_HIDDEN: usize = 64;

/// A validated NARX network. Parameters are held in one vector `θ`, laid out as
/// `[w (row-major, hidden × inputs), b1, v, b2]` — the order of [`Narx::param_jacobian`].
#[derive(Debug, Clone, PartialEq)]
pub struct Narx {
    ny: usize,
    nu: usize,
    hidden: usize,
    input_range: Range,
    output_range: Range,
    theta: Vec<f64>,
}

impl Narx {
    /// Validates stored weights.
    ///
    /// # Errors
    /// The first inconsistency found.
    pub fn new(w: &NarxWeights) -> Result<Self, NarxError> {
        let (ny, nu) = (w.output_delays, w.input_delays);
        if !(1..=MAX_DELAYS).contains(&ny) || !(1..=MAX_DELAYS).contains(&nu) {
            return Err(NarxError::Delays);
        }
        let hidden = w.hidden_weights.len();
        if !(1..=MAX_HIDDEN).contains(&hidden) {
            return Err(NarxError::Hidden);
        }
        if w.hidden_bias.len() != hidden
            || w.output_weights.len() != hidden
            || w.hidden_weights.iter().any(|r| r.len() != ny + nu)
        {
            return Err(NarxError::Shape);
        }
        if !w.input_range.valid() {
            return Err(NarxError::InputRange);
        }
        if !w.output_range.valid() {
            return Err(NarxError::OutputRange);
        }
        let mut theta = Vec::with_capacity(hidden * (ny + nu + 2) + 1);
        for r in &w.hidden_weights {
            theta.extend_from_slice(r);
        }
        theta.extend_from_slice(&w.hidden_bias);
        theta.extend_from_slice(&w.output_weights);
        theta.push(w.output_bias);
        if theta.iter().any(|x| !x.is_finite()) {
            return Err(NarxError::NonFinite);
        }
        Ok(Self {
            ny,
            nu,
            hidden,
            input_range: w.input_range,
            output_range: w.output_range,
            theta,
        })
    }

    /// A network with the given shape and parameter vector `θ` (layout of the type doc).
    ///
    /// # Errors
    /// Shape, range or finiteness as for [`Narx::new`].
    pub fn from_params(
        output_delays: usize,
        input_delays: usize,
        hidden: usize,
        input_range: Range,
        output_range: Range,
        theta: &[f64],
    ) -> Result<Self, NarxError> {
        let n = output_delays + input_delays;
        if theta.len() != hidden * (n + 2) + 1 {
            return Err(NarxError::Shape);
        }
        let w = NarxWeights {
            output_delays,
            input_delays,
            input_range,
            output_range,
            hidden_weights: (0..hidden)
                .map(|j| theta[j * n..(j + 1) * n].to_vec())
                .collect(),
            hidden_bias: theta[hidden * n..hidden * (n + 1)].to_vec(),
            output_weights: theta[hidden * (n + 1)..hidden * (n + 2)].to_vec(),
            output_bias: theta[hidden * (n + 2)],
        };
        Self::new(&w)
    }

    /// The stored form.
    #[must_use]
    pub fn weights(&self) -> NarxWeights {
        let n = self.inputs();
        let h = self.hidden;
        let t = &self.theta;
        NarxWeights {
            output_delays: self.ny,
            input_delays: self.nu,
            input_range: self.input_range,
            output_range: self.output_range,
            hidden_weights: (0..h).map(|j| t[j * n..(j + 1) * n].to_vec()).collect(),
            hidden_bias: t[h * n..h * (n + 1)].to_vec(),
            output_weights: t[h * (n + 1)..h * (n + 2)].to_vec(),
            output_bias: t[h * (n + 2)],
        }
    }

    /// `n_y`.
    #[must_use]
    pub fn output_delays(&self) -> usize {
        self.ny
    }

    /// `n_u`.
    #[must_use]
    pub fn input_delays(&self) -> usize {
        self.nu
    }

    /// Hidden neurons.
    #[must_use]
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Length of the regressor `φ`, `n_y + n_u`.
    #[must_use]
    pub fn inputs(&self) -> usize {
        self.ny + self.nu
    }

    /// Length of `θ`.
    #[must_use]
    pub fn n_params(&self) -> usize {
        self.theta.len()
    }

    /// The parameter vector `θ`.
    #[must_use]
    pub fn params(&self) -> &[f64] {
        &self.theta
    }

    /// Replaces `θ` (same length; the trainer's update). Returns false (and changes nothing)
    /// on a length mismatch or a non-finite value.
    pub fn set_params(&mut self, theta: &[f64]) -> bool {
        if theta.len() != self.theta.len() || theta.iter().any(|x| !x.is_finite()) {
            return false;
        }
        self.theta.copy_from_slice(theta);
        true
    }

    /// Input scaling.
    #[must_use]
    pub fn input_range(&self) -> Range {
        self.input_range
    }

    /// Output scaling.
    #[must_use]
    pub fn output_range(&self) -> Range {
        self.output_range
    }

    #[inline]
    fn split(&self) -> (&[f64], &[f64], &[f64], f64) {
        let n = self.inputs();
        let h = self.hidden;
        let t = &self.theta;
        (
            &t[..h * n],
            &t[h * n..h * (n + 1)],
            &t[h * (n + 1)..h * (n + 2)],
            t[h * (n + 2)],
        )
    }

    /// `ŷ(k+1)` (scaled) for the scaled regressor `φ` (length [`Narx::inputs`]).
    #[must_use]
    pub fn forward(&self, phi: &[f64]) -> f64 {
        let n = self.inputs();
        let (w, b1, v, b2) = self.split();
        let mut y = b2;
        for j in 0..self.hidden {
            let row = &w[j * n..(j + 1) * n];
            let z = b1[j] + dot(row, &phi[..n]);
            y += v[j] * z.tanh_fast();
        }
        y
    }

    /// `ŷ(k+1)` and its gradient with respect to the regressor, `∂ŷ/∂φ_l =
    /// Σ_j v_j·(1 − a_j²)·w_jl`, into `grad` (length [`Narx::inputs`]).
    pub fn forward_input_gradient(&self, phi: &[f64], grad: &mut [f64]) -> f64 {
        let n = self.inputs();
        let (w, b1, v, b2) = self.split();
        let grad = &mut grad[..n];
        grad.fill(0.0);
        let mut y = b2;
        for j in 0..self.hidden {
            let row = &w[j * n..(j + 1) * n];
            let a = (b1[j] + dot(row, &phi[..n])).tanh_fast();
            y += v[j] * a;
            let g = v[j] * (1.0 - a * a);
            for (gl, wl) in grad.iter_mut().zip(row) {
                *gl += g * wl;
            }
        }
        y
    }

    /// `ŷ(k+1)` and its Jacobian with respect to `θ` into `jac` (length
    /// [`Narx::n_params`], layout of the type doc): `∂ŷ/∂w_jl = v_j·(1 − a_j²)·φ_l`,
    /// `∂ŷ/∂b1_j = v_j·(1 − a_j²)`, `∂ŷ/∂v_j = a_j`, `∂ŷ/∂b2 = 1`.
    pub fn param_jacobian(&self, phi: &[f64], jac: &mut [f64]) -> f64 {
        let n = self.inputs();
        let h = self.hidden;
        let (w, b1, v, b2) = self.split();
        let mut y = b2;
        for j in 0..h {
            let row = &w[j * n..(j + 1) * n];
            let a = (b1[j] + dot(row, &phi[..n])).tanh_fast();
            y += v[j] * a;
            let g = v[j] * (1.0 - a * a);
            for (jl, p) in jac[j * n..(j + 1) * n].iter_mut().zip(&phi[..n]) {
                *jl = g * p;
            }
            jac[h * n + j] = g;
            jac[h * (n + 1) + j] = a;
        }
        jac[h * (n + 2)] = 1.0;
        y
    }

    /// `ŷ(k+1)`, its Jacobian with respect to `θ` into `jac` and its gradient with respect to
    /// the regressor into `grad` (both as above) in one pass.
    pub fn param_and_input_jacobian(&self, phi: &[f64], jac: &mut [f64], grad: &mut [f64]) -> f64 {
        let n = self.inputs();
        let h = self.hidden;
        let (w, b1, v, b2) = self.split();
        let grad = &mut grad[..n];
        grad.fill(0.0);
        let mut y = b2;
        for j in 0..h {
            let row = &w[j * n..(j + 1) * n];
            let a = (b1[j] + dot(row, &phi[..n])).tanh_fast();
            y += v[j] * a;
            let g = v[j] * (1.0 - a * a);
            for (jl, p) in jac[j * n..(j + 1) * n].iter_mut().zip(&phi[..n]) {
                *jl = g * p;
            }
            for (gl, wl) in grad.iter_mut().zip(row) {
                *gl += g * wl;
            }
            jac[h * n + j] = g;
            jac[h * (n + 1) + j] = a;
        }
        jac[h * (n + 2)] = 1.0;
        y
    }
}

/// `tanh` through one `exp` (`1 − 2/(e^(2z) + 1)`, exact to a few ulps, saturating
/// cleanly), about twice as fast as `f64::tanh` on the optimiser's hot path.
trait TanhFast {
    fn tanh_fast(self) -> f64;
}

impl TanhFast for f64 {
    #[inline]
    fn tanh_fast(self) -> f64 {
        1.0 - 2.0 / ((2.0 * self).exp() + 1.0)
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
