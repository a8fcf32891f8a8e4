//! Control laws of the `controllers` crate driven by the in-process scenario runner of the
//! `plant` crate: each adapter reads the sensor frames a controller would get over the bus and
//! turns the law's output into actuator commands; seed 000's braking tables, the markdown
//! report of every seed table, and plots. One error type, [`Error`], for the whole crate.

pub mod braking;
mod error;
pub mod laws;
pub mod markdown;
pub mod nn;
pub mod plots;
pub mod suspension;
pub mod sweep;

pub use error::Error;
