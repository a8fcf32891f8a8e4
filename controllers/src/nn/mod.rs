//! Seed 000 neural-network predictive control: NARX model, Levenberg–Marquardt training and the
//! receding-horizon optimiser.
