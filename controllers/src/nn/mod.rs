//! Seed 000 neural-network predictive control: NARX model, Levenberg–Marquardt training and the
//! receding-horizon optimiser.
//!
//! - [`narx`]: the network (eqs 18–19, Table 1b), forward pass, input gradient and Jacobian
//!   with respect to the weights;
//! - [`lm`]: Levenberg–Marquardt training with early stopping on a validation block
//!   (eqs 20–23);
//! - [`predictive`]: the optimiser of `J = Σ (ŷ − r)² + ρ·Σ Δu²` under input bounds
//!   (eqs 24–27, Table 1a).
//!
//! The weights are stored as JSON ([`NnWeightsFile`]); reading the file is the caller's (this
//! crate does no I/O).

pub mod lm;
pub mod narx;
pub mod predictive;

use serde::{Deserialize, Serialize};

pub use lm::{LmConfig, LmError, Sequence, SplitMix64, StopReason, TrainResult, train};
pub use narx::{Narx, NarxError, NarxWeights, Range};
pub use predictive::{
    Nnpc, NnpcConfig, NnpcConfigError, NnpcInput, NnpcOutput, NnpcState, OneStepModel,
};

/// One corner's trained network with its training record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CornerNetwork {
    /// Corner name (`fl`, `fr`, `rl`, `rr`).
    pub corner: String,
    /// NMSE on the training rows.
    pub training_nmse: f64,
    /// NMSE on the validation rows.
    pub validation_nmse: f64,
    /// NMSE of the persistence predictor on the same validation rows.
    pub persistence_validation_nmse: f64,
    /// Epochs run.
    pub epochs: usize,
    /// Why training stopped.
    pub stop: StopReason,
    /// The weights and scaling.
    pub network: NarxWeights,
}

/// The weights file: one network per corner (FL, FR, RL, RR), identified at one sample
/// period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NnWeightsFile {
    /// Sample period the networks were identified at, s.
    pub sample_period_s: f64,
    /// What `y` is (documentation).
    pub output: String,
    /// What `u` is (documentation).
    pub input: String,
    /// The networks, FL, FR, RL, RR.
    pub corners: Vec<CornerNetwork>,
}
