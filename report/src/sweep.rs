//! Sweeps: a grid of runs in parallel, one JSON per run, sharded.
