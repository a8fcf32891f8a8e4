//! NN-predictive air-suspension control in the loop: recording training data, training, the law.
