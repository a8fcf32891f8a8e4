//! The crate's error: why a law, a table, a plot or a sweep could not be made. Every variant
//! names what is at fault (the file, key, law, base, series); paths are shown as written.

use std::path::PathBuf;

use plant::metrics::MetricsError;
use plant::params::LoadError;
use plant::road::RoadError;
use plant::scenario::ScenarioError;
use plant::sensors::SensorConfigError;

use crate::plots::FONT_ENV;
use crate::suspension::law_names;

/// Why a law, a table, a plot or a sweep cannot be produced.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    // ------------------------------------------------------------------------- files
    /// A file or directory could not be read, written or created.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A TOML file malformed (syntax, unknown key, wrong type).
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        source: toml::de::Error,
    },
    /// A sweep record (JSON) could not be encoded or decoded.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
    /// A file's content the code cannot use: a value out of range, or a published-figures
    /// file that names a table, row or column the code does not know (or lacks one).
    #[error("{path}: {what}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        what: String,
    },
    /// A sweep grid (or a result file of one) with a value out of range or a reference to
    /// nothing.
    #[error("{path}: {key}: {message}")]
    InvalidKey {
        /// The file.
        path: PathBuf,
        /// The key at fault.
        key: String,
        /// What is wrong.
        message: String,
    },

    // ------------------------------------------------------------------------- laws
    /// A controller parameter rejected by the `controllers` crate.
    #[error("{path}: {source}")]
    Config {
        /// The file.
        path: PathBuf,
        /// Why.
        source: controllers::ConfigError,
    },
    /// An ABS or NN-predictive law's configuration value out of range or inconsistent; the
    /// message names the file and parameter.
    #[error("{0}")]
    LawConfig(String),
    /// An ABS or NN-predictive law needs something the vehicle does not have.
    #[error("{0}")]
    VehicleLacks(&'static str),
    /// A suspension law on a vehicle it does not apply to.
    #[error("law {law:?} on vehicle {vehicle:?}: {why}")]
    LawOnVehicle {
        /// The law.
        law: String,
        /// The vehicle.
        vehicle: String,
        /// What is missing.
        why: &'static str,
    },
    /// No such suspension law.
    #[error("unknown suspension law {0:?}; known: {known}", known = law_names().join(", "))]
    UnknownLaw(String),
    /// A suspension law other than passive needs a configuration file.
    #[error("law {0:?} needs a configuration file")]
    MissingConfig(String),

    // ------------------------------------------------------------------------- scenarios
    /// A scenario could not be loaded or run.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A braking table asked of a vehicle without longitudinal dynamics.
    #[error("{0}: not a braking car (model = \"full_air_braking\")")]
    NotBraking(PathBuf),

    // ------------------------------------------------------------------------- sweeps
    /// A sweep base's scenario.
    #[error("base {base:?}: {source}")]
    BaseScenario {
        /// The base's key.
        base: String,
        /// Why.
        source: Box<ScenarioError>,
    },
    /// A sweep base's vehicle file.
    #[error("base {base:?}: vehicle {path}: {source}")]
    BaseVehicle {
        /// The base's key.
        base: String,
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<LoadError>,
    },
    /// A sweep's road file.
    #[error("road {path}: {source}")]
    Road {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<RoadError>,
    },
    /// A sweep's sensor configuration.
    #[error("sensor_faults.{name}: {source}")]
    Sensors {
        /// Its key.
        name: String,
        /// Why.
        source: SensorConfigError,
    },
    /// A sweep controller cannot be built for a base it is listed for.
    #[error("base {base:?}, controller {controller:?}: {message}")]
    BaseController {
        /// The base's key.
        base: String,
        /// The controller's key.
        controller: String,
        /// Why.
        message: String,
    },
    /// A `--shard` argument that is not `i/n` with `0 <= i < n`.
    #[error("shard {0:?}: expected i/n with 0 <= i < n (e.g. 0/4)")]
    Shard(String),

    // ------------------------------------------------------------------------- plots
    /// The TrueType font for the plot labels is missing or unreadable.
    #[error(
        "plot font {path}: {reason}; install the Debian package fonts-dejavu-core \
         (apt-get install fonts-dejavu-core) or set {FONT_ENV} to a TrueType font file"
    )]
    Font {
        /// The font file tried.
        path: PathBuf,
        /// Why it failed.
        reason: String,
    },
    /// The plotting backend failed to draw or write the file.
    #[error("{path}: drawing failed: {message}")]
    Draw {
        /// The file being written.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// Nothing finite to plot.
    #[error("{what}: no finite data to plot")]
    NoData {
        /// The plot or series.
        what: String,
    },
    /// A plot series' x and y have different lengths.
    #[error("series {label:?}: {x_len} x values but {y_len} y values")]
    LengthMismatch {
        /// The series.
        label: String,
        /// Number of x values.
        x_len: usize,
        /// Number of y values.
        y_len: usize,
    },
    /// A spectrum could not be computed.
    #[error("spectrum of {label:?}: {source}")]
    Spectrum {
        /// The signal.
        label: String,
        /// Why.
        source: MetricsError,
    },
}
