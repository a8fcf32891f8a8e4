//! The vcan test batch: one test binary, so a VM (on kernels without vcan) boots once for all.
//! Run through `scripts/vcan/run` (`scripts/test` does); see `chassis_tests::Vcan`.

mod daemon;
mod demo;
mod faults;
mod latency;
mod lockstep;
mod realtime;
mod smoke;
mod vecu;
