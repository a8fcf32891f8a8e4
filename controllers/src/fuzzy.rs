//! Interval type-2 fuzzy supervisor (seed 000, eqs 53–61, Table 2).
//!
//! Two systems of the same structure generate the "desired tracks": one for the suspension
//! controller (inputs suspension deflection `d = zs − zu` and its rate `ḋ`), one for ABS
//! (inputs slip and slip rate). Each is a two-input, one-output IT2 system:
//!
//! 1. **Scaling** (eq. 53): `x1 = clamp(φ·input, −1, 1)`, `x2 = clamp(φ1·rate, −1, 1)`.
//! 2. **Fuzzifier**: five interval type-2 sets per input, labels NS, NM, ZE, PM, PB centred at
//!    −1, −0.5, 0, 0.5, 1. Each has an upper and a lower triangular membership function
//!    (same centre; upper half-width `w_u`, height 1; lower half-width `w_l ≤ w_u`, height
//!    `h_l ≤ 1`): the footprint of uncertainty lies between them. The seed's first label is
//!    "NS" although it is the most negative set (probably a misprint of NB); the name is kept.
//! 3. **Rules** (Table 2): 25 rules `IF x1 is A_i AND x2 is B_j THEN y is T[i][j]`, the
//!    tables read from the configuration. The firing interval of a rule is
//!    `[t(μ̲_Ai(x1), μ̲_Bj(x2)), t(μ̄_Ai(x1), μ̄_Bj(x2))]` with the t-norm `t` = product
//!    (default) or minimum.
//! 4. **Type reduction** (eqs 54–59): centre-of-sets. Each consequent set is represented by its
//!    centroid interval `[c_k − δ, c_k + δ]` (the centroid of an IT2 set symmetric about
//!    `c_k`), `δ` = `consequent_spread`. `y_l` and `y_r` are found by the Karnik–Mendel (KM)
//!    or the enhanced KM (EKM, Wu & Mendel 2009) iterations for the switch points `L` and `R`.
//!    Rules with the same consequent are summed first (their firing intervals add), which
//!    leaves the result unchanged and makes the reduction run over five points.
//! 5. **Defuzzifier** (eqs 60–61): `y = (y_l + y_r)/2 ∈ [−1, 1]`, `track = φ2·y` (or `φ3·y`).
//!
//! # How the tracks are used (documented choice; the seed does not say more)
//!
//! * Suspension: `track` is the desired suspension deflection (m) that the suspension
//!   controller (MPC, PID, NN-predictive) tracks at that corner.
//! * ABS: the first input is the slip deviation `S − S_target` and the second the slip rate
//!   `Ṡ`; `track` is an offset subtracted from the slip target (the nominal one: fixed, or
//!   scheduled on the identified surface, [`crate::abs::SlipSchedule`]), so a slip above
//!   target and rising lowers the target further and the PID releases pressure earlier (see
//!   [`crate::abs::AbsPidConfig::fuzzy`]).

use serde::{Deserialize, Serialize};

use crate::{Controller, finite_pos};

/// Number of linguistic labels per variable.
pub const LABELS: usize = 5;

/// A linguistic label, in increasing order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Label {
    /// The most negative set (centre −1); the seed calls it "Negative Small".
    NS,
    /// Negative medium (centre −0.5).
    NM,
    /// Zero (centre 0).
    ZE,
    /// Positive medium (centre 0.5).
    PM,
    /// Positive big (centre 1).
    PB,
}

impl Label {
    /// All labels in order.
    pub const ALL: [Label; LABELS] = [Label::NS, Label::NM, Label::ZE, Label::PM, Label::PB];

    /// Position in [`Label::ALL`].
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Centre on the normalised universe `[−1, 1]`.
    #[must_use]
    pub fn centre(self) -> f64 {
        -1.0 + 0.5 * self.index() as f64
    }

    /// The label mirrored about zero (NS ↔ PB, NM ↔ PM).
    #[must_use]
    pub const fn negated(self) -> Label {
        Label::ALL[LABELS - 1 - self.index()]
    }
}

/// A trapezoidal membership function `a ≤ b ≤ c ≤ d` with height `h` (a triangle when
/// `b = c`): 0 outside `(a, d)`, rising linearly on `[a, b]`, `h` on `[b, c]`, falling on
/// `[c, d]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    /// Left foot.
    pub a: f64,
    /// Left shoulder.
    pub b: f64,
    /// Right shoulder.
    pub c: f64,
    /// Right foot.
    pub d: f64,
    /// Height in `(0, 1]`.
    pub height: f64,
}

impl Trapezoid {
    /// A symmetric triangle.
    #[must_use]
    pub fn triangle(centre: f64, half_width: f64, height: f64) -> Self {
        Self {
            a: centre - half_width,
            b: centre,
            c: centre,
            d: centre + half_width,
            height,
        }
    }

    /// Membership of `x`.
    #[must_use]
    pub fn eval(&self, x: f64) -> f64 {
        if x <= self.a || x >= self.d {
            0.0
        } else if x < self.b {
            self.height * (x - self.a) / (self.b - self.a)
        } else if x <= self.c {
            self.height
        } else {
            self.height * (self.d - x) / (self.d - self.c)
        }
    }
}

/// An interval type-2 membership function: `lower(x) ≤ upper(x)` everywhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct It2Mf {
    /// Upper membership function.
    pub upper: Trapezoid,
    /// Lower membership function.
    pub lower: Trapezoid,
}

impl It2Mf {
    /// Membership interval `[lower, upper]` of `x`.
    #[must_use]
    pub fn eval(&self, x: f64) -> (f64, f64) {
        (self.lower.eval(x), self.upper.eval(x))
    }
}

/// Shape of the five input sets (triangles centred at −1, −0.5, 0, 0.5, 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MembershipConfig {
    /// Half-width of the upper triangles, in `(0.25, 2]`.
    pub upper_half_width: f64,
    /// Half-width of the lower triangles, in `(0.25, upper_half_width]` (so at least one
    /// lower membership is positive at every point of `[−1, 1]`).
    pub lower_half_width: f64,
    /// Height of the lower triangles, in `(0, 1]`.
    pub lower_height: f64,
}

/// t-norm for rule firing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TNorm {
    /// Algebraic product.
    #[default]
    Product,
    /// Minimum.
    Min,
}

impl TNorm {
    fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            TNorm::Product => a * b,
            TNorm::Min => a.min(b),
        }
    }
}

/// Type-reduction algorithm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TypeReduction {
    /// Karnik–Mendel iterations.
    Km,
    /// Enhanced Karnik–Mendel (Wu & Mendel 2009).
    #[default]
    Ekm,
}

/// One IT2 system: scaling, sets, rule table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct It2FisConfig {
    /// `φ`: scaling of the first input onto `[−1, 1]` (per input unit), > 0.
    pub input_scale: f64,
    /// `φ1`: scaling of the second input (the rate), > 0.
    pub rate_scale: f64,
    /// `φ2`/`φ3`: physical units of the track per unit of normalised output, > 0.
    pub output_scale: f64,
    /// Rule t-norm.
    #[serde(default)]
    pub tnorm: TNorm,
    /// Type reduction.
    #[serde(default)]
    pub type_reduction: TypeReduction,
    /// Input set shapes (shared by both inputs).
    pub membership: MembershipConfig,
    /// Half-width `δ` of the consequent centroid intervals, in `[0, 0.25)`.
    pub consequent_spread: f64,
    /// Rule table: `rules[i][j]` is the consequent for first input label i and second
    /// input label j (order NS, NM, ZE, PM, PB).
    pub rules: [[Label; LABELS]; LABELS],
}

/// Configuration of the two supervisors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FuzzySupervisorConfig {
    /// Suspension track generator (inputs `d`, `ḋ`).
    pub suspension: It2FisConfig,
    /// Braking track generator (inputs `S − S_target`, `Ṡ`).
    pub braking: It2FisConfig,
}

/// Which system a configuration error is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FuzzySystem {
    /// A stand-alone system.
    Single,
    /// `suspension`.
    Suspension,
    /// `braking`.
    Braking,
}

/// The parameter at fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FuzzyParam {
    /// `input_scale`.
    InputScale,
    /// `rate_scale`.
    RateScale,
    /// `output_scale`.
    OutputScale,
    /// `membership.upper_half_width`.
    UpperHalfWidth,
    /// `membership.lower_half_width`.
    LowerHalfWidth,
    /// `membership.lower_height`.
    LowerHeight,
    /// `consequent_spread`.
    ConsequentSpread,
}

impl FuzzyParam {
    fn key_and_range(self) -> (&'static str, &'static str) {
        match self {
            Self::InputScale => ("input_scale", "finite and > 0"),
            Self::RateScale => ("rate_scale", "finite and > 0"),
            Self::OutputScale => ("output_scale", "finite and > 0"),
            Self::UpperHalfWidth => ("membership.upper_half_width", "in (0.25, 2]"),
            Self::LowerHalfWidth => (
                "membership.lower_half_width",
                "in (0.25, membership.upper_half_width]",
            ),
            Self::LowerHeight => ("membership.lower_height", "in (0, 1]"),
            Self::ConsequentSpread => ("consequent_spread", "in [0, 0.25)"),
        }
    }
}

/// A fuzzy configuration error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("fuzzy.{}{}: must be {}", system_prefix(*.system), .param.key_and_range().0, .param.key_and_range().1)]
pub struct FuzzyConfigError {
    /// Which system.
    pub system: FuzzySystem,
    /// Which parameter.
    pub param: FuzzyParam,
}

fn system_prefix(s: FuzzySystem) -> &'static str {
    match s {
        FuzzySystem::Single => "",
        FuzzySystem::Suspension => "suspension.",
        FuzzySystem::Braking => "braking.",
    }
}

/// Input of one evaluation (physical units).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct It2Input {
    /// First input (`d` in m, or `S − S_target`).
    pub value: f64,
    /// Second input, its rate (`ḋ` in m/s, or `Ṡ` in 1/s).
    pub rate: f64,
}

/// Output of one evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct It2Output {
    /// Normalised, clamped first input.
    pub x1: f64,
    /// Normalised, clamped second input.
    pub x2: f64,
    /// Left end of the type-reduced set.
    pub y_l: f64,
    /// Right end of the type-reduced set.
    pub y_r: f64,
    /// `(y_l + y_r)/2`, in `[−1, 1]`.
    pub y: f64,
    /// `output_scale · y`, physical units.
    pub track: f64,
    /// Number of rules whose upper firing strength is positive.
    pub rules_fired: u8,
}

/// A validated IT2 fuzzy system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct It2Fis {
    config: It2FisConfig,
    mfs: [It2Mf; LABELS],
    y_left: [f64; LABELS],
    y_right: [f64; LABELS],
}

impl It2Fis {
    /// Validates a stand-alone system.
    ///
    /// # Errors
    /// The first parameter out of range.
    pub fn new(config: It2FisConfig) -> Result<Self, FuzzyConfigError> {
        Self::new_in(config, FuzzySystem::Single)
    }

    fn new_in(config: It2FisConfig, system: FuzzySystem) -> Result<Self, FuzzyConfigError> {
        let err = |param| FuzzyConfigError { system, param };
        if !finite_pos(config.input_scale) {
            return Err(err(FuzzyParam::InputScale));
        }
        if !finite_pos(config.rate_scale) {
            return Err(err(FuzzyParam::RateScale));
        }
        if !finite_pos(config.output_scale) {
            return Err(err(FuzzyParam::OutputScale));
        }
        let m = config.membership;
        if !(m.upper_half_width > 0.25 && m.upper_half_width <= 2.0) {
            return Err(err(FuzzyParam::UpperHalfWidth));
        }
        if !(m.lower_half_width > 0.25 && m.lower_half_width <= m.upper_half_width) {
            return Err(err(FuzzyParam::LowerHalfWidth));
        }
        if !(m.lower_height > 0.0 && m.lower_height <= 1.0) {
            return Err(err(FuzzyParam::LowerHeight));
        }
        if !(config.consequent_spread >= 0.0 && config.consequent_spread < 0.25) {
            return Err(err(FuzzyParam::ConsequentSpread));
        }
        let mfs = Label::ALL.map(|l| It2Mf {
            upper: Trapezoid::triangle(l.centre(), m.upper_half_width, 1.0),
            lower: Trapezoid::triangle(l.centre(), m.lower_half_width, m.lower_height),
        });
        let d = config.consequent_spread;
        Ok(Self {
            config,
            mfs,
            y_left: Label::ALL.map(|l| l.centre() - d),
            y_right: Label::ALL.map(|l| l.centre() + d),
        })
    }

    /// The input sets, in label order.
    #[must_use]
    pub fn membership_functions(&self) -> &[It2Mf; LABELS] {
        &self.mfs
    }

    /// Firing intervals summed per consequent label, `(lower, upper)`, for normalised inputs.
    #[must_use]
    pub fn firing_by_consequent(&self, x1: f64, x2: f64) -> ([f64; LABELS], [f64; LABELS], u8) {
        let m1 = self.mfs.map(|mf| mf.eval(x1));
        let m2 = self.mfs.map(|mf| mf.eval(x2));
        let t = self.config.tnorm;
        let mut lo = [0.0; LABELS];
        let mut hi = [0.0; LABELS];
        let mut fired = 0u8;
        for (i, &(l1, u1)) in m1.iter().enumerate() {
            if u1 == 0.0 {
                continue;
            }
            for (j, &(l2, u2)) in m2.iter().enumerate() {
                let fu = t.apply(u1, u2);
                if fu == 0.0 {
                    continue;
                }
                let k = self.config.rules[i][j].index();
                lo[k] += t.apply(l1, l2);
                hi[k] += fu;
                fired += 1;
            }
        }
        (lo, hi, fired)
    }

    /// Evaluates the system for physical inputs.
    #[must_use]
    pub fn evaluate(&self, input: &It2Input) -> It2Output {
        let c = &self.config;
        let x1 = clamp_unit(c.input_scale * input.value);
        let x2 = clamp_unit(c.rate_scale * input.rate);
        let (lo, hi, fired) = self.firing_by_consequent(x1, x2);
        let (y_l, y_r) = match c.type_reduction {
            TypeReduction::Km => (
                km_left(&self.y_left, &lo, &hi),
                km_right(&self.y_right, &lo, &hi),
            ),
            TypeReduction::Ekm => (
                ekm_left(&self.y_left, &lo, &hi),
                ekm_right(&self.y_right, &lo, &hi),
            ),
        };
        // With validated sets at least one rule fires with a positive lower strength at every
        // point of [−1, 1]; a NaN input is the only way to get here with nothing fired.
        let (y_l, y_r) = match (y_l, y_r) {
            (Some(l), Some(r)) => (l, r),
            _ => (0.0, 0.0),
        };
        let y = 0.5 * (y_l + y_r);
        It2Output {
            x1,
            x2,
            y_l,
            y_r,
            y,
            track: c.output_scale * y,
            rules_fired: fired,
        }
    }
}

fn clamp_unit(x: f64) -> f64 {
    if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) }
}

impl Controller for It2Fis {
    type Config = It2FisConfig;
    type State = ();
    type Input = It2Input;
    type Output = It2Output;

    fn config(&self) -> &It2FisConfig {
        &self.config
    }

    fn new_state(&self) {}

    fn step(&self, _state: &mut (), input: &It2Input, _dt: f64) -> It2Output {
        self.evaluate(input)
    }

    fn reset(&self, _state: &mut ()) {}
}

/// The two supervisors of seed 000.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzySupervisor {
    config: FuzzySupervisorConfig,
    /// Suspension track generator.
    pub suspension: It2Fis,
    /// Braking track generator.
    pub braking: It2Fis,
}

impl FuzzySupervisor {
    /// Validates both systems.
    ///
    /// # Errors
    /// The first parameter out of range, with its system.
    pub fn new(config: FuzzySupervisorConfig) -> Result<Self, FuzzyConfigError> {
        Ok(Self {
            config,
            suspension: It2Fis::new_in(config.suspension, FuzzySystem::Suspension)?,
            braking: It2Fis::new_in(config.braking, FuzzySystem::Braking)?,
        })
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &FuzzySupervisorConfig {
        &self.config
    }
}

// ---------------------------------------------------------------------------------------
// Type reduction. `y` must be sorted ascending; `lo[i] ≤ hi[i]` are the firing bounds.
// Left end: y_l = min over f ∈ [lo, hi] of Σ f·y / Σ f, attained with the upper strengths
// on the points below y_l and the lower strengths above (switch point L).
// Right end: y_r = max, lower strengths below y_r and upper above (switch point R).
// Each returns None when no point has a positive upper strength.
// ---------------------------------------------------------------------------------------

/// Weighted average with `hi` on the first `split` points and `lo` on the rest (`left`), or
/// the reverse (`!left`).
fn switched_average(y: &[f64], lo: &[f64], hi: &[f64], split: usize, left: bool) -> (f64, f64) {
    let mut a = 0.0;
    let mut b = 0.0;
    for i in 0..y.len() {
        let below = i < split;
        let f = if below == left { hi[i] } else { lo[i] };
        a += f * y[i];
        b += f;
    }
    (a, b)
}

/// Number of points `≤ v`.
fn count_le(y: &[f64], v: f64) -> usize {
    y.iter().take_while(|&&yi| yi <= v).count()
}

fn midpoint_average(y: &[f64], lo: &[f64], hi: &[f64]) -> Option<f64> {
    let mut a = 0.0;
    let mut b = 0.0;
    for i in 0..y.len() {
        let f = 0.5 * (lo[i] + hi[i]);
        a += f * y[i];
        b += f;
    }
    (b > 0.0).then(|| a / b)
}

fn km(y: &[f64], lo: &[f64], hi: &[f64], left: bool) -> Option<f64> {
    let n = y.len().min(lo.len()).min(hi.len());
    let (y, lo, hi) = (&y[..n], &lo[..n], &hi[..n]);
    let mut yp = midpoint_average(y, lo, hi)?;
    let mut split = usize::MAX;
    // KM converges in at most n iterations; the bound only guards against NaN input.
    for _ in 0..=n + 1 {
        let s = count_le(y, yp);
        if s == split {
            break;
        }
        split = s;
        let (a, b) = switched_average(y, lo, hi, split, left);
        if b <= 0.0 {
            break;
        }
        yp = a / b;
    }
    Some(yp)
}

/// Karnik–Mendel iterations for the left end `y_l`.
#[must_use]
pub fn km_left(y: &[f64], lo: &[f64], hi: &[f64]) -> Option<f64> {
    km(y, lo, hi, true)
}

/// Karnik–Mendel iterations for the right end `y_r`.
#[must_use]
pub fn km_right(y: &[f64], lo: &[f64], hi: &[f64]) -> Option<f64> {
    km(y, lo, hi, false)
}

fn ekm(y: &[f64], lo: &[f64], hi: &[f64], left: bool) -> Option<f64> {
    let n = y.len().min(lo.len()).min(hi.len());
    let (y, lo, hi) = (&y[..n], &lo[..n], &hi[..n]);
    if n == 0 || hi.iter().sum::<f64>() <= 0.0 {
        return None;
    }
    // Wu & Mendel's initial switch points: round(n/2.4) for y_l, round(n/1.7) for y_r.
    let mut split = if left {
        (n as f64 / 2.4).round() as usize
    } else {
        (n as f64 / 1.7).round() as usize
    }
    .min(n);
    let (mut a, mut b) = switched_average(y, lo, hi, split, left);
    if b <= 0.0 {
        // The initial guess weighs only zero strengths: restart from the midpoint estimate.
        split = count_le(y, midpoint_average(y, lo, hi)?);
        (a, b) = switched_average(y, lo, hi, split, left);
        if b <= 0.0 {
            return None;
        }
    }
    for _ in 0..=n + 1 {
        let yp = a / b;
        let s = count_le(y, yp);
        if s == split {
            return Some(yp);
        }
        // Points between the old and new switch change from one bound to the other.
        let (from, to) = if s > split { (split, s) } else { (s, split) };
        let mut da = 0.0;
        let mut db = 0.0;
        for i in from..to {
            da += y[i] * (hi[i] - lo[i]);
            db += hi[i] - lo[i];
        }
        // Left: points moving below the switch gain their upper strength. Right: they lose it.
        let sign = if (s > split) == left { 1.0 } else { -1.0 };
        a += sign * da;
        b += sign * db;
        split = s;
        if b <= 0.0 {
            break;
        }
    }
    Some(a / b)
}

/// Enhanced Karnik–Mendel (EKM) for the left end `y_l`.
#[must_use]
pub fn ekm_left(y: &[f64], lo: &[f64], hi: &[f64]) -> Option<f64> {
    ekm(y, lo, hi, true)
}

/// Enhanced Karnik–Mendel (EKM) for the right end `y_r`.
#[must_use]
pub fn ekm_right(y: &[f64], lo: &[f64], hi: &[f64]) -> Option<f64> {
    ekm(y, lo, hi, false)
}
