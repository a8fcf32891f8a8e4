//! chassisd: the real-time chassis controller daemon over SocketCAN.
//!
//! - [`config`]: TOML configuration, typed and validated before any socket opens; the plan
//!   and bus load printed by `chassisd check-config`.
//! - [`io`]: the [`io::Transport`] trait, SocketCAN (kernel filters, error frames, receive
//!   timestamps) and in-memory transports.
//! - [`engine`]: one tick as data: drain, E2E check, mailbox, supervisor, laws, safety gate,
//!   send, record. Allocation-free after construction.
//! - [`control`], [`estimator`]: the boundary to the `controllers` crate and the body/wheel
//!   velocity estimator.
//! - [`supervisor`], [`safety`]: modes and the safety gate.
//! - [`clock`], [`rt`]: the clock abstraction, the real-time thread and its two runners
//!   (absolute deadlines, or one tick per `PLANT_SYNC`).
//! - [`telemetry`], [`status`]: histograms, events, snapshots, tick records; the status socket.
//! - [`daemon`]: [`run`] — the daemon: loop thread plus tokio for everything else.

pub mod clock;
pub mod config;
pub mod control;
pub mod daemon;
pub mod engine;
pub mod estimator;
pub mod inproc;
pub mod io;
pub mod rt;
pub mod safety;
pub mod status;
pub mod supervisor;
pub mod telemetry;

pub use config::{Config, ConfigError, EX_CONFIG};
pub use daemon::{Shutdown, Summary, run, run_with};

/// Errors of the daemon library (configuration errors are [`ConfigError`]).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The controllers crate rejected a law's parameters.
    #[error("controller configuration: {0}")]
    Controller(controllers::ConfigError),
    /// The CAN interface cannot be opened or set up.
    #[error("CAN interface {interface}: {source}")]
    Can {
        /// Interface.
        interface: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A thread cannot be started.
    #[error("cannot start a thread: {0}")]
    Thread(std::io::Error),
    /// The tokio runtime cannot be built.
    #[error("cannot start the runtime: {0}")]
    Runtime(std::io::Error),
    /// The status socket cannot be bound.
    #[error("telemetry.status_socket {path}: {source}")]
    Status {
        /// Path.
        path: std::path::PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The recording file cannot be created.
    #[error("telemetry.record_file {path}: {source}")]
    Record {
        /// Path.
        path: std::path::PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The in-process run cannot simulate the scenario ([`inproc`]).
    #[error("scenario: {0}")]
    Scenario(#[from] plant::scenario::ScenarioError),
    /// A bug.
    #[error("internal error: {0}")]
    Internal(&'static str),
}

impl Error {
    /// The process exit status for this error: [`EX_CONFIG`] where the configuration names
    /// something that cannot be used (the status socket, the recording file), else 1.
    #[must_use]
    pub fn exit_code(&self) -> u8 {
        match self {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            Self::Config(_) | Self::Status { .. } | Self::Record { .. } => EX_CONFIG as u8,
            _ => 1,
        }
    }
}
