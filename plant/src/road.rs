//! Road profiles: road height and vertical velocity under each of the four wheels.
//!
//! # Model
//!
//! A road is two *tracks* (left, right), each a height profile along the path of the front
//! axle. The front wheels read their track at the front-axle position `s`; the rear wheels read
//! the same track at `s - wheelbase`, so at a constant speed `v` they see the front input
//! delayed by `wheelbase / v` (seed 000 eqs 63–64: "rear wheels see the same input delayed by
//! L/Ux"). Each side has an amplitude factor (`left_gain`, `right_gain`; seed 000 halves the
//! right side to excite roll).
//!
//! Profiles the seeds define in time (`x(t)`, `a·(1 − cos ωt)`, `A·sin ωt`) are painted on the
//! road at the configured nominal speed: time `τ` on the profile is distance `v_nom·τ`. Spatial
//! profiles (bump width, random roads) are defined in metres. Either way the road can be read
//! at a constant speed by time ([`Road::at`], [`Road::all`]) or at a varying speed (braking) by
//! distance ([`Road::at_distance`]).
//!
//! # Real-time use
//!
//! [`Road::new`] does all the work (random draws, FFT, allocation). Evaluation afterwards is
//! a handful of arithmetic operations on precomputed data and never allocates, so the plant
//! integrator can call it at every RK4 stage (`t`, `t + h/2`, `t + h`). Shapes are evaluated in
//! closed form (exact at any `t`); random roads are stored on a uniform spatial grid and linearly
//! interpolated, so height is continuous and `zdot` is the slope of the segment (exactly the
//! derivative of the interpolated height between grid points).
//!
//! # Determinism
//!
//! Random roads draw from `rand::rngs::StdRng::seed_from_u64(seed)`: the same configuration
//! and seed give the same road, bit for bit, for a given `rand` version (pinned by the lock
//! file). The left track is drawn first, then the independent part of the right track.

use std::f64::consts::{PI, TAU};
use std::path::Path;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use realfft::RealFftPlanner;
use realfft::num_complex::Complex;
use serde::{Deserialize, Serialize};

/// Largest number of grid points one sampled track may have (each is 8 bytes).
pub const MAX_TRACK_SAMPLES: usize = 1 << 25;

/// Grid points per wavelength of the shortest ISO 8608 wavelength (`1 / max_wavenumber`).
/// Linear interpolation at 16 points per wavelength keeps the mid-segment amplitude of the
/// shortest wave within 2 % of its true value.
pub const ISO_POINTS_PER_SHORTEST_WAVELENGTH: f64 = 16.0;

/// Reference wavenumber of ISO 8608, cycles/m.
pub const ISO_N0_CYCLES_PER_M: f64 = 0.1;

/// Errors from building a road. Every variant names the parameter at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoadError {
    /// A parameter is out of its valid range.
    #[error("road parameter `{parameter}` = {value} is invalid: must be {requirement}")]
    InvalidParameter {
        /// Dotted path of the parameter, e.g. `profile.amplitude_m`.
        parameter: &'static str,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        requirement: &'static str,
    },
    /// A sampled track would be too large.
    #[error(
        "road parameter `{parameter}` makes the track need {samples} grid points \
         (limit {MAX_TRACK_SAMPLES})"
    )]
    TooManySamples {
        /// The parameter that sets the track size.
        parameter: &'static str,
        /// Grid points that would be needed.
        samples: f64,
    },
    /// A segment of a sequence is invalid.
    #[error("road `profile.segments[{index}]`: {source}")]
    Segment {
        /// Index of the segment in the file.
        index: usize,
        /// What is wrong with it (parameter paths are relative to the segment).
        source: Box<RoadError>,
    },
    /// The TOML text is not a valid road configuration.
    #[error("invalid road configuration: {0}")]
    Parse(String),
    /// The configuration file could not be read.
    #[error("cannot read road configuration {path}: {message}")]
    Io {
        /// File path as given.
        path: String,
        /// Operating-system message.
        message: String,
    },
}

/// Nominal forward speed of the vehicle over the road. TOML: `speed = { kmh = 3.08 }` or
/// `speed = { mps = 20.0 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Speed {
    /// Metres per second.
    Mps(f64),
    /// Kilometres per hour.
    Kmh(f64),
}

impl Speed {
    /// The speed in m/s.
    #[must_use]
    pub fn mps(self) -> f64 {
        match self {
            Self::Mps(v) => v,
            Self::Kmh(v) => v / 3.6,
        }
    }
}

/// A road as it appears in a scenario or `configs/roads/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadConfig {
    /// Nominal forward speed. Sets the rear-wheel delay (`wheelbase / speed`), maps time-defined
    /// profiles onto the road, and is the speed [`Road::at`] assumes.
    pub speed: Speed,
    /// Amplitude factor of the left track (FL, RL), dimensionless. Default 1.
    #[serde(default = "unit_gain")]
    pub left_gain: f64,
    /// Amplitude factor of the right track (FR, RR), dimensionless. Default 1.
    #[serde(default = "unit_gain")]
    pub right_gain: f64,
    /// Flat lead-in, m: the profile is blended in with a raised cosine over the first
    /// `lead_in_m` of travel and is flat before (where the rear wheels start), so a car that
    /// starts at rest on level ground meets the profile gradually. Default 0 (none).
    #[serde(default)]
    pub lead_in_m: f64,
    /// The profile shape.
    pub profile: Profile,
}

fn unit_gain() -> f64 {
    1.0
}

/// The road profiles of the seeds and of ISO 8608. TOML: a `[profile]` table with
/// `kind = "<snake_case name>"` and the variant's fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Profile {
    /// `z = A·(1 − cos(2π·s/D))` over one bump of width `D` (seed 000 eq 62; seed 001 §1.1.3).
    CosineBump(CosineBump),
    /// `z = a·(1 − cos(2π·f·t))` over one period (seed 003 eq 4).
    CosineBumpTimed(CosineBumpTimed),
    /// `z = A·sin(ω·t)` (seed 002).
    Sine(Sine),
    /// A step of height `H`, ideal or with a raised-cosine rise (seeds 002, 004).
    Step(Step),
    /// A sine clipped to its positive (speed bump) or negative (pothole) half-waves (seed 004
    /// §3.9: sine → transport delay → saturation).
    HalfSines(HalfSines),
    /// Gaussian random road from the first-order filter `dx/ds = −ρ·x + w` (seed 000 eq 64).
    FirstOrderRandom(FirstOrderRandom),
    /// ISO 8608 random road of a class A–H.
    Iso8608(Iso8608),
    /// Profiles laid end to end along the road (e.g. a bump, then a random road), each over
    /// its own stretch and blended in and out so the road stays continuous.
    Sequence(Sequence),
}

/// Profiles one after another along the road. TOML: `kind = "sequence"`, `taper_m`, then one
/// `[[profile.segments]]` per stretch with `from_m`, `to_m` and a `[profile.segments.profile]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sequence {
    /// Length of the raised-cosine blend at each end of a segment, m (0: hard edges).
    #[serde(default)]
    pub taper_m: f64,
    /// The stretches, in any order; where two overlap their heights add.
    pub segments: Vec<Segment>,
}

/// One stretch of a [`Sequence`]: `profile` evaluated at the distance from `from_m`, so a
/// profile's own start (`start_s`, distance 0) is at the segment's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Front-axle distance where the stretch begins, m.
    pub from_m: f64,
    /// Front-axle distance where it ends, m.
    pub to_m: f64,
    /// The profile over this stretch (not itself a sequence).
    pub profile: Profile,
}

/// One `1 − cos` bump of a given width on the road (seed 000 eq 62, seed 001 §1.1.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CosineBump {
    /// Coefficient `A` of `A·(1 − cos)`, m; the bump's peak height is `2·A`.
    pub amplitude_m: f64,
    /// Bump width along the road `D`, m.
    pub length_m: f64,
    /// Time the front axle reaches the bump at the nominal speed, s. Default 0.
    #[serde(default)]
    pub start_s: f64,
}

/// One `1 − cos` bump of a given duration (seed 003 eq 4: `a·(1 − cos ωt)` over one period).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CosineBumpTimed {
    /// Coefficient `a` of `a·(1 − cos)`, m; peak height `2·a`.
    pub amplitude_m: f64,
    /// Bump frequency `ω/2π`, Hz; the bump lasts `1/f`.
    pub frequency_hz: f64,
    /// Time the bump starts at the front axle, s. Default 0.
    #[serde(default)]
    pub start_s: f64,
}

/// `z = A·sin(ω·(t − start))` for `t ≥ start`, 0 before (seed 002).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    /// Amplitude `A`, m.
    pub amplitude_m: f64,
    /// Angular frequency `ω`, rad/s.
    pub angular_frequency_rad_s: f64,
    /// Start time at the front axle, s. Default 0.
    #[serde(default)]
    pub start_s: f64,
}

/// A step of height `H` at `start_s` (seeds 002 and 004).
///
/// With `rise_s = 0` the step is ideal: `z` jumps and `zdot` is 0 everywhere (the impulse is
/// not representable), so a model with road-velocity input (tire damping) sees no impulse and
/// should be given a finite rise. With `rise_s > 0`, `z = H·(1 − cos(π·u))/2`,
/// `u = (t − start)/rise ∈ [0, 1]`, with its exact derivative.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// Step height `H`, m (negative for a step down).
    pub height_m: f64,
    /// Time the step starts at the front axle, s. Default 0.
    #[serde(default)]
    pub start_s: f64,
    /// Duration of the raised-cosine rise, s; 0 for an ideal step. Default 0.
    #[serde(default)]
    pub rise_s: f64,
}

/// Which half-waves of the sine [`HalfSines`] keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HalfSinePolarity {
    /// Positive half-waves, saturation to `[0, A]` (speed bumps).
    Bump,
    /// Negative half-waves, saturation to `[−A, 0]` (potholes).
    Pothole,
}

/// `z = sat(A·sin(2π·f·(t − start)))`, saturated to `[0, A]` for bumps or `[−A, 0]` for
/// potholes, for `start ≤ t < start + count/f` (seed 004 §3.9). A pothole's first half-wave
/// begins half a period after `start`, as with the seed's saturation block.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HalfSines {
    /// Sine amplitude `A` (the bump height or pothole depth), m.
    pub amplitude_m: f64,
    /// Sine frequency, Hz; each half-wave lasts `1/(2f)`.
    pub frequency_hz: f64,
    /// Start of the sine at the front axle, s. Default 0.
    #[serde(default)]
    pub start_s: f64,
    /// Bumps or potholes.
    pub polarity: HalfSinePolarity,
    /// Number of half-waves kept (one per sine period); absent for an endless series.
    #[serde(default)]
    pub count: Option<u32>,
}

/// First-order filtered white noise (seed 000 eq 64).
///
/// Seed 000 writes `ẋ = Ux·w − ρ·Ux·x`, i.e. `dx/ds = w − ρ·x` along the road. The seed's noise
/// "intensity `2·σ²·ρ·Ux`" is read as the one that makes the stationary variance `σ²` (its
/// stated road variance): the process has spatial PSD `G(n) = 4·σ²·ρ / (ρ² + (2π·n)²)`
/// (one-sided, m³, `n` in cycles/m), or in time at speed `v`,
/// `G(f) = 4·σ²·ρ·v / ((ρ·v)² + (2π·f)²)` m²/Hz. It is generated by the exact discretisation
/// on a grid of spacing `Δs`: `x[k+1] = e^(−ρΔs)·x[k] + σ·√(1 − e^(−2ρΔs))·ν[k]`, `ν ~ N(0,1)`,
/// `x[0] ~ N(0, σ²)` (stationary from the start). The grid starts one wheelbase behind the
/// front axle so the rear wheels also see the stationary road; beyond `length_m` the track
/// holds its last height (`zdot = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirstOrderRandom {
    /// Inverse correlation length `ρ`, 1/m.
    pub rho_per_m: f64,
    /// Road height variance `σ²`, mm².
    pub variance_mm2: f64,
    /// Road length ahead of the front axle at t = 0, m.
    pub length_m: f64,
    /// Grid spacing `Δs`, m.
    pub sample_spacing_m: f64,
    /// Correlation coefficient `c ∈ [0, 1]` between left and right tracks:
    /// `right = c·left + √(1 − c²)·independent`. Default 0 (independent, as seed 000's
    /// "per wheel" noise).
    #[serde(default)]
    pub left_right_correlation: f64,
}

/// ISO 8608 road roughness class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Iso8608Class {
    /// Very good.
    A,
    /// Good.
    B,
    /// Average.
    C,
    /// Poor.
    D,
    /// Very poor.
    E,
    /// Class F.
    F,
    /// Class G.
    G,
    /// Class H.
    H,
}

impl Iso8608Class {
    /// Displacement PSD at `n0 = 0.1` cycles/m, m³: the geometric mean of the class's range in
    /// ISO 8608's classification (A 16, B 64, C 256, … H 262 144 × 10⁻⁶ m³; ×4 per class).
    #[must_use]
    pub fn gd_n0_m3(self) -> f64 {
        let index = match self {
            Self::A => 0,
            Self::B => 1,
            Self::C => 2,
            Self::D => 3,
            Self::E => 4,
            Self::F => 5,
            Self::G => 6,
            Self::H => 7,
        };
        16e-6 * 4f64.powi(index)
    }
}

/// ISO 8608 random road: displacement PSD `Gd(n) = Gd(n0)·(n/n0)^−2`, `n0 = 0.1` cycles/m,
/// waviness 2, band-limited to `[min, max]` wavenumber.
///
/// Generated as a sum of cosines on the wavenumber grid `n_k = k/length_m` with amplitudes
/// `√(2·Gd(n_k)·Δn)` and phases uniform in `[0, 2π)` (so the PSD is exact in expectation and
/// the variance is `∫Gd dn`), summed by one inverse real FFT onto a grid of at least
/// [`ISO_POINTS_PER_SHORTEST_WAVELENGTH`] points per shortest wavelength. The track is periodic
/// with period `length_m` (it wraps; there is no end). Right track:
/// `right = c·left + √(1 − c²)·independent`, same PSD, coherence `c²` at all wavenumbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Iso8608 {
    /// Roughness class.
    pub class: Iso8608Class,
    /// Period of the generated track, m; must be at least `1 / min_wavenumber`.
    pub length_m: f64,
    /// Lowest wavenumber generated, cycles/m. Default 0.01.
    #[serde(default = "iso_default_min_wavenumber")]
    pub min_wavenumber_cycles_per_m: f64,
    /// Highest wavenumber generated, cycles/m. Default 10.
    #[serde(default = "iso_default_max_wavenumber")]
    pub max_wavenumber_cycles_per_m: f64,
    /// Left/right correlation coefficient `c ∈ [0, 1]`. Default 0 (independent tracks).
    #[serde(default)]
    pub left_right_correlation: f64,
}

fn iso_default_min_wavenumber() -> f64 {
    0.01
}

fn iso_default_max_wavenumber() -> f64 {
    10.0
}

impl RoadConfig {
    /// Parses a road configuration from TOML text.
    ///
    /// # Errors
    /// [`RoadError::Parse`] for malformed TOML, unknown fields or wrong types.
    pub fn from_toml_str(text: &str) -> Result<Self, RoadError> {
        toml::from_str(text).map_err(|e| RoadError::Parse(e.to_string()))
    }

    /// Reads and parses a road configuration file.
    ///
    /// # Errors
    /// [`RoadError::Io`] if the file cannot be read, [`RoadError::Parse`] if it is invalid.
    pub fn load(path: &Path) -> Result<Self, RoadError> {
        let text = std::fs::read_to_string(path).map_err(|e| RoadError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every parameter's range (the same checks [`Road::new`] makes).
    ///
    /// # Errors
    /// [`RoadError::InvalidParameter`] naming the first parameter out of range.
    pub fn validate(&self) -> Result<(), RoadError> {
        positive("speed", self.speed.mps())?;
        non_negative("left_gain", self.left_gain)?;
        non_negative("right_gain", self.right_gain)?;
        non_negative("lead_in_m", self.lead_in_m)?;
        validate_profile(&self.profile)
    }
}

fn validate_profile(profile: &Profile) -> Result<(), RoadError> {
    match profile {
        Profile::CosineBump(p) => {
            finite("profile.amplitude_m", p.amplitude_m)?;
            positive("profile.length_m", p.length_m)?;
            finite("profile.start_s", p.start_s)?;
        }
        Profile::CosineBumpTimed(p) => {
            finite("profile.amplitude_m", p.amplitude_m)?;
            positive("profile.frequency_hz", p.frequency_hz)?;
            finite("profile.start_s", p.start_s)?;
        }
        Profile::Sine(p) => {
            finite("profile.amplitude_m", p.amplitude_m)?;
            positive("profile.angular_frequency_rad_s", p.angular_frequency_rad_s)?;
            finite("profile.start_s", p.start_s)?;
        }
        Profile::Step(p) => {
            finite("profile.height_m", p.height_m)?;
            finite("profile.start_s", p.start_s)?;
            non_negative("profile.rise_s", p.rise_s)?;
        }
        Profile::HalfSines(p) => {
            non_negative("profile.amplitude_m", p.amplitude_m)?;
            positive("profile.frequency_hz", p.frequency_hz)?;
            finite("profile.start_s", p.start_s)?;
        }
        Profile::FirstOrderRandom(p) => {
            positive("profile.rho_per_m", p.rho_per_m)?;
            non_negative("profile.variance_mm2", p.variance_mm2)?;
            positive("profile.length_m", p.length_m)?;
            positive("profile.sample_spacing_m", p.sample_spacing_m)?;
            unit_interval("profile.left_right_correlation", p.left_right_correlation)?;
        }
        Profile::Iso8608(p) => {
            positive("profile.length_m", p.length_m)?;
            positive(
                "profile.min_wavenumber_cycles_per_m",
                p.min_wavenumber_cycles_per_m,
            )?;
            positive(
                "profile.max_wavenumber_cycles_per_m",
                p.max_wavenumber_cycles_per_m,
            )?;
            if p.max_wavenumber_cycles_per_m <= p.min_wavenumber_cycles_per_m {
                return Err(RoadError::InvalidParameter {
                    parameter: "profile.max_wavenumber_cycles_per_m",
                    value: p.max_wavenumber_cycles_per_m,
                    requirement: "greater than min_wavenumber_cycles_per_m",
                });
            }
            if p.length_m * p.min_wavenumber_cycles_per_m < 1.0 {
                return Err(RoadError::InvalidParameter {
                    parameter: "profile.length_m",
                    value: p.length_m,
                    requirement: "at least 1 / min_wavenumber_cycles_per_m",
                });
            }
            unit_interval("profile.left_right_correlation", p.left_right_correlation)?;
        }
        Profile::Sequence(p) => {
            non_negative("profile.taper_m", p.taper_m)?;
            if p.segments.is_empty() {
                return Err(RoadError::InvalidParameter {
                    parameter: "profile.segments",
                    value: 0.0,
                    requirement: "at least one segment",
                });
            }
            for (index, seg) in p.segments.iter().enumerate() {
                let check = || -> Result<(), RoadError> {
                    non_negative("from_m", seg.from_m)?;
                    if !(seg.to_m.is_finite() && seg.to_m > seg.from_m) {
                        return Err(RoadError::InvalidParameter {
                            parameter: "to_m",
                            value: seg.to_m,
                            requirement: "finite and greater than from_m",
                        });
                    }
                    if 2.0 * p.taper_m > seg.to_m - seg.from_m {
                        return Err(RoadError::InvalidParameter {
                            parameter: "to_m",
                            value: seg.to_m,
                            requirement: "at least 2·taper_m beyond from_m",
                        });
                    }
                    if matches!(seg.profile, Profile::Sequence(_)) {
                        return Err(RoadError::InvalidParameter {
                            parameter: "profile.kind",
                            value: 0.0,
                            requirement: "not a sequence (sequences do not nest)",
                        });
                    }
                    validate_profile(&seg.profile)
                };
                check().map_err(|e| RoadError::Segment {
                    index,
                    source: Box::new(e),
                })?;
            }
        }
    }
    Ok(())
}

fn finite(parameter: &'static str, value: f64) -> Result<(), RoadError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(RoadError::InvalidParameter {
            parameter,
            value,
            requirement: "finite",
        })
    }
}

fn positive(parameter: &'static str, value: f64) -> Result<(), RoadError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(RoadError::InvalidParameter {
            parameter,
            value,
            requirement: "finite and > 0",
        })
    }
}

fn non_negative(parameter: &'static str, value: f64) -> Result<(), RoadError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(RoadError::InvalidParameter {
            parameter,
            value,
            requirement: "finite and ≥ 0",
        })
    }
}

fn unit_interval(parameter: &'static str, value: f64) -> Result<(), RoadError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(RoadError::InvalidParameter {
            parameter,
            value,
            requirement: "within [0, 1]",
        })
    }
}

/// A wheel position. The order (and [`Wheel::index`]) follows seed 000's numbering 1–4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wheel {
    /// Front left (seed 000 wheel 1).
    FrontLeft,
    /// Front right (wheel 2).
    FrontRight,
    /// Rear left (wheel 3).
    RearLeft,
    /// Rear right (wheel 4).
    RearRight,
}

impl Wheel {
    /// All four wheels in index order.
    pub const ALL: [Self; 4] = [
        Self::FrontLeft,
        Self::FrontRight,
        Self::RearLeft,
        Self::RearRight,
    ];

    /// 0 FL, 1 FR, 2 RL, 3 RR.
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Self::FrontLeft => 0,
            Self::FrontRight => 1,
            Self::RearLeft => 2,
            Self::RearRight => 3,
        }
    }

    /// Whether the wheel is on the right side.
    #[must_use]
    pub fn is_right(self) -> bool {
        matches!(self, Self::FrontRight | Self::RearRight)
    }

    /// Whether the wheel is on the rear axle.
    #[must_use]
    pub fn is_rear(self) -> bool {
        matches!(self, Self::RearLeft | Self::RearRight)
    }
}

/// Road input under one wheel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RoadSample {
    /// Road height, m, positive up.
    pub z_m: f64,
    /// Road vertical velocity `dz/dt`, m/s.
    pub zdot_mps: f64,
}

/// A road ready for evaluation. Build once with [`Road::new`]; evaluation allocates nothing.
#[derive(Debug, Clone)]
pub struct Road {
    left: Track,
    right: Track,
    left_gain: f64,
    right_gain: f64,
    speed_mps: f64,
    wheelbase_m: f64,
    lead_in: Option<Window>,
}

impl Road {
    /// Builds the road for a vehicle of the given wheelbase (front to rear axle, m; 0 for a
    /// quarter car, which makes the rear wheels see the front input undelayed) from a seed.
    ///
    /// # Errors
    /// [`RoadError::InvalidParameter`] for an out-of-range parameter (including `wheelbase_m`),
    /// [`RoadError::TooManySamples`] if a random track would exceed [`MAX_TRACK_SAMPLES`].
    pub fn new(config: &RoadConfig, wheelbase_m: f64, seed: u64) -> Result<Self, RoadError> {
        config.validate()?;
        non_negative("wheelbase_m", wheelbase_m)?;
        let speed_mps = config.speed.mps();
        let (left, right) = tracks(&config.profile, speed_mps, wheelbase_m, seed)?;
        Ok(Self {
            left,
            right,
            left_gain: config.left_gain,
            right_gain: config.right_gain,
            speed_mps,
            wheelbase_m,
            lead_in: (config.lead_in_m > 0.0).then_some(Window {
                from_m: 0.0,
                to_m: f64::INFINITY,
                taper_m: config.lead_in_m,
            }),
        })
    }

    /// Road input under `wheel` at time `t_s` at the nominal speed (front axle at `speed·t`).
    #[must_use]
    pub fn at(&self, wheel: Wheel, t_s: f64) -> RoadSample {
        self.at_distance(wheel, self.speed_mps * t_s, self.speed_mps)
    }

    /// Road input under all four wheels at time `t_s`, in [`Wheel::index`] order.
    #[must_use]
    pub fn all(&self, t_s: f64) -> [RoadSample; 4] {
        Wheel::ALL.map(|w| self.at(w, t_s))
    }

    /// Road input under `wheel` when the front axle has travelled `s_front_m` from its t = 0
    /// position and the vehicle moves at `speed_mps` (`zdot = dz/ds · speed`). Use this when
    /// the speed varies (braking).
    #[must_use]
    pub fn at_distance(&self, wheel: Wheel, s_front_m: f64, speed_mps: f64) -> RoadSample {
        let s = if wheel.is_rear() {
            s_front_m - self.wheelbase_m
        } else {
            s_front_m
        };
        let (track, gain) = if wheel.is_right() {
            (&self.right, self.right_gain)
        } else {
            (&self.left, self.left_gain)
        };
        let (mut z, mut dz_ds) = track.eval(s, self.speed_mps);
        if let Some(w) = &self.lead_in {
            let (k, dk) = w.weight(s);
            dz_ds = k * dz_ds + dk * z;
            z *= k;
        }
        RoadSample {
            z_m: gain * z,
            zdot_mps: gain * dz_ds * speed_mps,
        }
    }

    /// Nominal speed, m/s.
    #[must_use]
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// Wheelbase the road was built for, m.
    #[must_use]
    pub fn wheelbase_m(&self) -> f64 {
        self.wheelbase_m
    }

    /// Delay of the rear wheels' input behind the front at the nominal speed, s.
    #[must_use]
    pub fn rear_delay_s(&self) -> f64 {
        self.wheelbase_m / self.speed_mps
    }

    /// Distance the front axle can travel before a non-periodic random track runs out (it then
    /// holds its last height); infinite for closed-form and periodic profiles.
    #[must_use]
    pub fn valid_distance_m(&self) -> f64 {
        self.left.valid_until_m().min(self.right.valid_until_m())
    }

    /// [`Road::valid_distance_m`] as a time at the nominal speed, s.
    #[must_use]
    pub fn valid_until_s(&self) -> f64 {
        self.valid_distance_m() / self.speed_mps
    }

    /// Grid spacing of the random tracks, m (`None` for closed-form profiles).
    #[must_use]
    pub fn sample_spacing_m(&self) -> Option<f64> {
        match &self.left {
            Track::Sampled(t) => Some(t.ds_m),
            Track::Shape(_) => None,
            Track::Sequence(segments) => segments.iter().find_map(|(_, t)| match t {
                Track::Sampled(t) => Some(t.ds_m),
                _ => None,
            }),
        }
    }
}

/// The left and right tracks of a profile.
fn tracks(
    profile: &Profile,
    speed_mps: f64,
    wheelbase_m: f64,
    seed: u64,
) -> Result<(Track, Track), RoadError> {
    Ok(match profile {
        Profile::CosineBump(p) => pair(Track::Shape(Shape::CosineBump {
            amplitude_m: p.amplitude_m,
            start_s: p.start_s,
            duration_s: p.length_m / speed_mps,
        })),
        Profile::CosineBumpTimed(p) => pair(Track::Shape(Shape::CosineBump {
            amplitude_m: p.amplitude_m,
            start_s: p.start_s,
            duration_s: 1.0 / p.frequency_hz,
        })),
        Profile::Sine(p) => pair(Track::Shape(Shape::Sine {
            amplitude_m: p.amplitude_m,
            omega_rad_s: p.angular_frequency_rad_s,
            start_s: p.start_s,
        })),
        Profile::Step(p) => pair(Track::Shape(Shape::Step {
            height_m: p.height_m,
            start_s: p.start_s,
            rise_s: p.rise_s,
        })),
        Profile::HalfSines(p) => pair(Track::Shape(Shape::HalfSines {
            amplitude_m: p.amplitude_m,
            omega_rad_s: TAU * p.frequency_hz,
            start_s: p.start_s,
            end_s: p
                .count
                .map_or(f64::INFINITY, |n| p.start_s + f64::from(n) / p.frequency_hz),
            pothole: p.polarity == HalfSinePolarity::Pothole,
        })),
        Profile::FirstOrderRandom(p) => first_order_tracks(p, wheelbase_m, seed)?,
        Profile::Iso8608(p) => iso8608_tracks(p, seed)?,
        Profile::Sequence(p) => {
            let mut left = Vec::with_capacity(p.segments.len());
            let mut right = Vec::with_capacity(p.segments.len());
            for (index, seg) in p.segments.iter().enumerate() {
                // Each segment gets its own random seed so two random stretches differ.
                let seg_seed =
                    seed.wrapping_add(0x9E37_79B9_7F4A_7C15_u64.wrapping_mul(index as u64 + 1));
                let (l, r) =
                    tracks(&seg.profile, speed_mps, wheelbase_m, seg_seed).map_err(|e| {
                        RoadError::Segment {
                            index,
                            source: Box::new(e),
                        }
                    })?;
                let window = Window {
                    from_m: seg.from_m,
                    to_m: seg.to_m,
                    taper_m: p.taper_m,
                };
                left.push((window, l));
                right.push((window, r));
            }
            (Track::Sequence(left), Track::Sequence(right))
        }
    })
}

fn pair(track: Track) -> (Track, Track) {
    (track.clone(), track)
}

#[derive(Debug, Clone)]
enum Track {
    /// Closed-form profile in profile time `τ = s / v_nom`.
    Shape(Shape),
    /// Uniform spatial grid, linearly interpolated.
    Sampled(SampledTrack),
    /// Segments, each over its window of distance, evaluated from the window's start.
    Sequence(Vec<(Window, Track)>),
}

/// Where a sequence segment applies, with a raised-cosine blend of `taper_m` at each end.
#[derive(Debug, Clone, Copy)]
struct Window {
    from_m: f64,
    to_m: f64,
    taper_m: f64,
}

impl Window {
    /// Weight `w` and `dw/ds` at `s_m` (0 outside, 1 inside the tapers).
    fn weight(&self, s_m: f64) -> (f64, f64) {
        if s_m < self.from_m || s_m >= self.to_m {
            return (0.0, 0.0);
        }
        let t = self.taper_m;
        if t <= 0.0 {
            return (1.0, 0.0);
        }
        let edge = |x: f64| {
            // w = (1 − cos(π·x/t))/2 over 0 ≤ x ≤ t.
            let a = std::f64::consts::PI * x / t;
            (
                0.5 * (1.0 - a.cos()),
                0.5 * std::f64::consts::PI / t * a.sin(),
            )
        };
        if s_m < self.from_m + t {
            edge(s_m - self.from_m)
        } else if s_m > self.to_m - t {
            let (w, dw) = edge(self.to_m - s_m);
            (w, -dw)
        } else {
            (1.0, 0.0)
        }
    }
}

impl Track {
    /// Height (m) and slope `dz/ds` at front-axle-relative position `s_m`.
    fn eval(&self, s_m: f64, nominal_speed_mps: f64) -> (f64, f64) {
        match self {
            Self::Shape(shape) => {
                let (z, dz_dtau) = shape.eval(s_m / nominal_speed_mps);
                (z, dz_dtau / nominal_speed_mps)
            }
            Self::Sampled(track) => track.eval(s_m),
            Self::Sequence(segments) => {
                let (mut z, mut dz) = (0.0, 0.0);
                for (window, track) in segments {
                    let (w, dw) = window.weight(s_m);
                    if w > 0.0 || dw != 0.0 {
                        let (zi, dzi) = track.eval(s_m - window.from_m, nominal_speed_mps);
                        z += w * zi;
                        dz += w * dzi + dw * zi;
                    }
                }
                (z, dz)
            }
        }
    }

    fn valid_until_m(&self) -> f64 {
        match self {
            Self::Shape(_) => f64::INFINITY,
            Self::Sampled(t) if t.periodic => f64::INFINITY,
            Self::Sampled(t) => t.s0_m + t.ds_m * (t.z.len() - 1) as f64,
            // A segment's random track is only used over its own window.
            Self::Sequence(segments) => segments
                .iter()
                .filter(|(w, t)| t.valid_until_m() < w.to_m - w.from_m)
                .map(|(w, t)| w.from_m + t.valid_until_m())
                .fold(f64::INFINITY, f64::min),
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Shape {
    CosineBump {
        amplitude_m: f64,
        start_s: f64,
        duration_s: f64,
    },
    Sine {
        amplitude_m: f64,
        omega_rad_s: f64,
        start_s: f64,
    },
    Step {
        height_m: f64,
        start_s: f64,
        rise_s: f64,
    },
    HalfSines {
        amplitude_m: f64,
        omega_rad_s: f64,
        start_s: f64,
        end_s: f64,
        pothole: bool,
    },
}

impl Shape {
    /// Height (m) and `dz/dτ` (m/s) at profile time `tau`.
    fn eval(&self, tau: f64) -> (f64, f64) {
        match *self {
            // Seed 000 eq 62 / seed 001 §1.1.3 / seed 003 eq 4: A·(1 − cos(2π·u)), u ∈ [0, 1].
            Self::CosineBump {
                amplitude_m,
                start_s,
                duration_s,
            } => {
                let u = (tau - start_s) / duration_s;
                if (0.0..=1.0).contains(&u) {
                    let (sin, cos) = (TAU * u).sin_cos();
                    (
                        amplitude_m * (1.0 - cos),
                        amplitude_m * TAU / duration_s * sin,
                    )
                } else {
                    (0.0, 0.0)
                }
            }
            // Seed 002: A·sin(ω·t).
            Self::Sine {
                amplitude_m,
                omega_rad_s,
                start_s,
            } => {
                if tau >= start_s {
                    let (sin, cos) = (omega_rad_s * (tau - start_s)).sin_cos();
                    (amplitude_m * sin, amplitude_m * omega_rad_s * cos)
                } else {
                    (0.0, 0.0)
                }
            }
            // Seeds 002/004: step, optionally with a raised-cosine rise.
            Self::Step {
                height_m,
                start_s,
                rise_s,
            } => {
                let dt = tau - start_s;
                if dt < 0.0 {
                    (0.0, 0.0)
                } else if dt >= rise_s {
                    (height_m, 0.0)
                } else {
                    let (sin, cos) = (PI * dt / rise_s).sin_cos();
                    (
                        0.5 * height_m * (1.0 - cos),
                        0.5 * height_m * PI / rise_s * sin,
                    )
                }
            }
            // Seed 004 §3.9: sine, saturated to one sign.
            Self::HalfSines {
                amplitude_m,
                omega_rad_s,
                start_s,
                end_s,
                pothole,
            } => {
                if tau < start_s || tau >= end_s {
                    return (0.0, 0.0);
                }
                let (sin, cos) = (omega_rad_s * (tau - start_s)).sin_cos();
                let keep = if pothole { sin < 0.0 } else { sin > 0.0 };
                if keep {
                    (amplitude_m * sin, amplitude_m * omega_rad_s * cos)
                } else {
                    (0.0, 0.0)
                }
            }
        }
    }
}

#[derive(Debug, Clone)]
struct SampledTrack {
    /// Heights at `s0_m + k·ds_m`, m.
    z: Vec<f64>,
    s0_m: f64,
    ds_m: f64,
    /// Wraps with period `z.len()·ds_m` if true; otherwise holds the end values.
    periodic: bool,
}

impl SampledTrack {
    fn eval(&self, s_m: f64) -> (f64, f64) {
        let n = self.z.len();
        let x = (s_m - self.s0_m) / self.ds_m;
        if self.periodic {
            let x = x.rem_euclid(n as f64);
            // `as usize` saturates; rem_euclid keeps x in [0, n], and x == n only by rounding.
            let i = (x.floor() as usize).min(n - 1);
            let frac = x - i as f64;
            let z0 = self.z[i];
            let z1 = self.z[if i + 1 == n { 0 } else { i + 1 }];
            (z0 + frac * (z1 - z0), (z1 - z0) / self.ds_m)
        } else if x <= 0.0 {
            (self.z[0], 0.0)
        } else if x >= (n - 1) as f64 {
            (self.z[n - 1], 0.0)
        } else {
            let i = (x.floor() as usize).min(n - 2);
            let frac = x - i as f64;
            let (z0, z1) = (self.z[i], self.z[i + 1]);
            (z0 + frac * (z1 - z0), (z1 - z0) / self.ds_m)
        }
    }
}

fn check_samples(parameter: &'static str, samples: f64) -> Result<usize, RoadError> {
    if samples.is_finite() && samples <= MAX_TRACK_SAMPLES as f64 {
        Ok(samples as usize)
    } else {
        Err(RoadError::TooManySamples { parameter, samples })
    }
}

/// Mixes an independent track into the left one: `c·left + √(1 − c²)·independent`.
fn mix_right(left: &[f64], mut independent: Vec<f64>, c: f64) -> Vec<f64> {
    let k = (1.0 - c * c).max(0.0).sqrt();
    for (r, &l) in independent.iter_mut().zip(left) {
        *r = c * l + k * *r;
    }
    independent
}

/// Seed 000 eq 64, exact discretisation of the first-order shaping filter (see
/// [`FirstOrderRandom`]).
fn first_order_tracks(
    p: &FirstOrderRandom,
    wheelbase_m: f64,
    seed: u64,
) -> Result<(Track, Track), RoadError> {
    let span = p.length_m + wheelbase_m;
    let intervals = check_samples(
        "profile.sample_spacing_m",
        (span / p.sample_spacing_m).ceil(),
    )?;
    let n = intervals.max(1) + 1;
    let sigma = (p.variance_mm2 * 1e-6).sqrt();
    let phi = (-p.rho_per_m * p.sample_spacing_m).exp();
    let drive = sigma * (1.0 - phi * phi).sqrt();
    let mut rng = StdRng::seed_from_u64(seed);
    let draw = |rng: &mut StdRng| -> Vec<f64> {
        let mut z = Vec::with_capacity(n);
        let first: f64 = StandardNormal.sample(rng);
        let mut x = sigma * first;
        z.push(x);
        for _ in 1..n {
            let nu: f64 = StandardNormal.sample(rng);
            x = phi * x + drive * nu;
            z.push(x);
        }
        z
    };
    let left = draw(&mut rng);
    let independent = draw(&mut rng);
    let right = mix_right(&left, independent, p.left_right_correlation);
    let make = |z| SampledTrack {
        z,
        s0_m: -wheelbase_m,
        ds_m: p.sample_spacing_m,
        periodic: false,
    };
    Ok((Track::Sampled(make(left)), Track::Sampled(make(right))))
}

/// ISO 8608 road by random-phase sum of cosines through one inverse FFT (see [`Iso8608`]).
fn iso8608_tracks(p: &Iso8608, seed: u64) -> Result<(Track, Track), RoadError> {
    let length = p.length_m;
    let min_points =
        (length * p.max_wavenumber_cycles_per_m * ISO_POINTS_PER_SHORTEST_WAVELENGTH).ceil();
    let mut n = check_samples("profile.length_m", min_points)?;
    n += n % 2; // even length: bins 0..=n/2
    let ds = length / n as f64;
    let dn = 1.0 / length;
    let gd_n0 = p.class.gd_n0_m3();
    let k_lo = (p.min_wavenumber_cycles_per_m * length).ceil() as usize;
    let k_hi = ((p.max_wavenumber_cycles_per_m * length).floor() as usize).min(n / 2 - 1);

    let mut planner = RealFftPlanner::<f64>::new();
    let inverse = planner.plan_fft_inverse(n);
    let mut rng = StdRng::seed_from_u64(seed);
    let draw = |rng: &mut StdRng| -> Vec<f64> {
        let mut spectrum = inverse.make_input_vec();
        for (k, bin) in spectrum.iter_mut().enumerate().take(k_hi + 1).skip(k_lo) {
            let wavenumber = k as f64 * dn;
            let gd = gd_n0 * (wavenumber / ISO_N0_CYCLES_PER_M).powi(-2);
            let amplitude = (2.0 * gd * dn).sqrt();
            let phase = rng.random_range(0.0..TAU);
            // The unnormalised inverse real FFT gives Σ 2·Re(X_k·e^{i2πkm/n}), so X_k = A/2·e^{iφ}
            // yields Σ A·cos(2π·n_k·s + φ).
            *bin = Complex::from_polar(0.5 * amplitude, phase);
        }
        let mut z = inverse.make_output_vec();
        // DC and Nyquist bins are zero (k_lo ≥ 1, k_hi < n/2), as the inverse requires.
        inverse
            .process(&mut spectrum, &mut z)
            .expect("buffer lengths come from the same plan");
        z
    };
    let left = draw(&mut rng);
    let independent = draw(&mut rng);
    let right = mix_right(&left, independent, p.left_right_correlation);
    let make = |z| SampledTrack {
        z,
        s0_m: 0.0,
        ds_m: ds,
        periodic: true,
    };
    Ok((Track::Sampled(make(left)), Track::Sampled(make(right))))
}
