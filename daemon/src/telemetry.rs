//! What the loop publishes: fixed-bucket histograms, latched faults, events for the log, status
//! snapshots and tick records. All `Copy`, fixed size: the loop pushes them into preallocated
//! single-producer rings ([`rtrb`]) and never allocates, formats, locks or logs itself.

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};

use chassis_can::e2e::E2eStats;
use chassis_can::messages::{ChassisdStatus, Mode, SuspController};
use serde::Serialize;

use crate::io::{Input, TransportError};

// ------------------------------------------------------------------------------------------
// Histogram
// ------------------------------------------------------------------------------------------

const SUB: u32 = 16;
const LINEAR_LIMIT: u64 = 512; // below: 32 ns wide buckets
const MAX_EXP: u32 = 36; // up to 2^37 ns ≈ 137 s
/// Number of buckets of a [`Histogram`].
pub const BUCKETS: usize = (SUB + (MAX_EXP - 9 + 1) * SUB) as usize;

/// A fixed-bucket, log-linear histogram of nanosecond durations: 32 ns buckets below 512 ns,
/// then 16 buckets per power of two (6.25 % resolution). Recording is a few integer
/// operations; no allocation.
#[derive(Debug, Clone, Copy)]
pub struct Histogram {
    counts: [u32; BUCKETS],
    /// Samples recorded.
    pub count: u64,
    /// Largest sample, exact.
    pub max_ns: u64,
    /// Sum of the samples (for the mean).
    pub sum_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

fn bucket(v: u64) -> usize {
    if v < LINEAR_LIMIT {
        #[allow(clippy::cast_possible_truncation)]
        return (v >> 5) as usize;
    }
    let e = (63 - v.leading_zeros()).min(MAX_EXP);
    let m = ((v >> (e - 4)) & u64::from(SUB - 1)) as u32;
    let m = if 63 - v.leading_zeros() > MAX_EXP {
        SUB - 1
    } else {
        m
    };
    (SUB + (e - 9) * SUB + m) as usize
}

fn bucket_upper(i: usize) -> u64 {
    #[allow(clippy::cast_possible_truncation)]
    let i = i as u32;
    if i < SUB {
        return u64::from(i + 1) << 5;
    }
    let e = 9 + (i - SUB) / SUB;
    let m = (i - SUB) % SUB;
    u64::from(SUB + m + 1) << (e - 4)
}

impl Histogram {
    /// Empty.
    #[must_use]
    pub const fn new() -> Self {
        Self {
            counts: [0; BUCKETS],
            count: 0,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// Records one duration.
    pub fn record(&mut self, ns: u64) {
        let b = bucket(ns);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns = self.sum_ns.saturating_add(ns);
    }

    /// The `q` quantile (0..=1) as the upper edge of its bucket, never above the maximum.
    #[must_use]
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return bucket_upper(i).min(self.max_ns);
            }
        }
        self.max_ns
    }

    /// Mean, ns.
    #[must_use]
    pub fn mean(&self) -> u64 {
        self.sum_ns.checked_div(self.count).unwrap_or(0)
    }

    /// p50/p99/max summary.
    #[must_use]
    pub fn summary(&self) -> HistogramSummary {
        HistogramSummary {
            count: self.count,
            p50_us: us(self.quantile(0.50)),
            p99_us: us(self.quantile(0.99)),
            p999_us: us(self.quantile(0.999)),
            max_us: us(self.max_ns),
            mean_us: us(self.mean()),
        }
    }
}

#[allow(clippy::cast_precision_loss)]
fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// What the status endpoint shows of a histogram.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct HistogramSummary {
    /// Samples.
    pub count: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
    /// Mean, µs.
    pub mean_us: f64,
}

// ------------------------------------------------------------------------------------------
// Faults
// ------------------------------------------------------------------------------------------

/// A fault bit of `CHASSISD_STATUS`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// A required input timed out.
    InputTimeout = 0,
    /// A required input timed out, frames with a bad CRC coming in place of its genuine ones.
    InputCrc = 1,
    /// A required input timed out, frames with repeated or jumping counters coming in place of
    /// its genuine ones.
    InputCounter = 2,
    /// Bus-off.
    BusOff = 3,
    /// Error-passive.
    BusErrorPassive = 4,
    /// Interface down.
    IfaceDown = 5,
    /// Missed deadlines.
    Overrun = 6,
    /// The safety gate clamped a command.
    SafetyClamp = 7,
    /// The actuator ECU reported a fallback state.
    ActuatorFallback = 8,
    /// A sensor value failed a plausibility (range) check.
    SensorRange = 9,
    /// Lockstep SYNC stopped.
    SyncLost = 10,
    /// Internal error.
    Internal = 11,
}

impl Fault {
    /// All faults, bit order.
    pub const ALL: [Self; 12] = [
        Self::InputTimeout,
        Self::InputCrc,
        Self::InputCounter,
        Self::BusOff,
        Self::BusErrorPassive,
        Self::IfaceDown,
        Self::Overrun,
        Self::SafetyClamp,
        Self::ActuatorFallback,
        Self::SensorRange,
        Self::SyncLost,
        Self::Internal,
    ];

    /// Name as in the DBC (`Fault…` signal without the prefix).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::InputTimeout => "InputTimeout",
            Self::InputCrc => "InputCrc",
            Self::InputCounter => "InputCounter",
            Self::BusOff => "BusOff",
            Self::BusErrorPassive => "BusErrorPassive",
            Self::IfaceDown => "IfaceDown",
            Self::Overrun => "Overrun",
            Self::SafetyClamp => "SafetyClamp",
            Self::ActuatorFallback => "ActuatorFallback",
            Self::SensorRange => "SensorRange",
            Self::SyncLost => "SyncLost",
            Self::Internal => "Internal",
        }
    }
}

/// Latched fault bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Faults(pub u16);

impl Faults {
    /// Sets a bit; true when it was not set before.
    pub fn latch(&mut self, f: Fault) -> bool {
        let bit = 1u16 << f as u16;
        let new = self.0 & bit == 0;
        self.0 |= bit;
        new
    }

    /// True when `f` is latched.
    #[must_use]
    pub const fn has(self, f: Fault) -> bool {
        self.0 & (1 << f as u16) != 0
    }

    /// Names of the latched faults.
    #[must_use]
    pub fn names(self) -> Vec<&'static str> {
        Fault::ALL
            .into_iter()
            .filter(|f| self.has(*f))
            .map(Fault::name)
            .collect()
    }

    /// Writes the bits into a heartbeat.
    pub fn apply(self, s: &mut ChassisdStatus) {
        s.fault_input_timeout = self.has(Fault::InputTimeout);
        s.fault_input_crc = self.has(Fault::InputCrc);
        s.fault_input_counter = self.has(Fault::InputCounter);
        s.fault_bus_off = self.has(Fault::BusOff);
        s.fault_bus_error_passive = self.has(Fault::BusErrorPassive);
        s.fault_iface_down = self.has(Fault::IfaceDown);
        s.fault_overrun = self.has(Fault::Overrun);
        s.fault_safety_clamp = self.has(Fault::SafetyClamp);
        s.fault_actuator_fallback = self.has(Fault::ActuatorFallback);
        s.fault_sensor_range = self.has(Fault::SensorRange);
        s.fault_sync_lost = self.has(Fault::SyncLost);
        s.fault_internal = self.has(Fault::Internal);
    }
}

// ------------------------------------------------------------------------------------------
// Events (for the log) and snapshots (for the status endpoint)
// ------------------------------------------------------------------------------------------

/// Why the supervisor changed mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// Start-up finished.
    Started,
    /// All required inputs valid for the arming time.
    InputsValid,
    /// A required input became invalid.
    InputInvalid(Input),
    /// The interface went down or disappeared.
    IfaceDown,
    /// The controller reported bus-off.
    BusOff,
    /// Lockstep SYNC stopped.
    SyncLost,
    /// Degraded for longer than allowed.
    DegradedTooLong,
    /// The blocking condition cleared and the hold time passed.
    Cleared,
    /// Shutdown requested.
    Shutdown,
    /// Internal error (encoding, non-finite output).
    Internal,
}

/// Something the log should say. Sent from the loop through a ring; formatted elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The supervisor changed mode.
    Mode {
        /// From.
        from: Mode,
        /// To.
        to: Mode,
        /// Why.
        reason: Reason,
    },
    /// An input's validity changed.
    Validity {
        /// Which.
        input: Input,
        /// New validity.
        valid: bool,
        /// True when it timed out.
        timed_out: bool,
    },
    /// A fault bit was latched for the first time.
    Fault(Fault),
    /// The suspension law in the loop changed.
    Law {
        /// From.
        from: SuspController,
        /// To.
        to: SuspController,
    },
    /// An error frame arrived.
    ErrorFrame {
        /// Class bits (`can_id` without `CAN_ERR_FLAG`).
        bits: u32,
        /// Data bytes (details per class).
        data: [u8; 8],
    },
    /// Link state change seen by the loop.
    Link {
        /// Up again (true) or down (false).
        up: bool,
        /// The error that showed it down.
        error: Option<TransportError>,
    },
    /// The bus-off condition cleared.
    BusOffRecovered {
        /// Because the controller reported a restart (else: traffic flowed again).
        restarted: bool,
    },
    /// Deadlines missed.
    Overrun {
        /// How many.
        missed: u64,
        /// How late the tick ended after its deadline, ns.
        late_ns: u64,
    },
    /// A send failed (other than interface down).
    SendFailed {
        /// CAN ID.
        id: u16,
        /// Error.
        error: TransportError,
    },
    /// The loop suppressed a command because its inputs were stale.
    StaleSuppressed,
    /// The shutdown sequence sent the safe command set.
    SafeSetSent,
}

/// Per-input status in a snapshot.
#[derive(Debug, Clone, Copy, Default)]
pub struct InputStatus {
    /// Validity (E2E and a recent in-range value).
    pub valid: bool,
    /// Missing for longer than its timeout.
    pub timed_out: bool,
    /// Required for Active.
    pub required: bool,
    /// E2E counters.
    pub stats: E2eStats,
    /// Frames whose E2E was good but a value was outside the DBC range (not used).
    pub range_errors: u32,
    /// Age of the latest accepted frame at snapshot time, ns (`u64::MAX`: never).
    pub age_ns: u64,
}

/// Frame counters.
#[derive(Debug, Clone, Copy, Default, Serialize, serde::Deserialize)]
pub struct FrameCounters {
    /// Frames received (data frames of our IDs).
    pub rx_frames: u64,
    /// Frames with an ID we do not use (should be none: kernel filters).
    pub rx_unknown: u64,
    /// Error frames.
    pub error_frames: u64,
    /// Frames sent.
    pub tx_frames: u64,
    /// Sends that failed.
    pub tx_errors: u64,
    /// Sends refused by the transmit-ID whitelist.
    pub tx_blocked: u64,
    /// Commands replaced by the safe value because their inputs were stale.
    pub stale_suppressed: u64,
    /// Commands changed by the safety gate (bounds or slew).
    pub clamped: u64,
    /// Tick records dropped because the recorder lagged.
    pub records_dropped: u64,
}

/// The loop's state as the status endpoint shows it.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot {
    /// Loop time, ns.
    pub now_ns: u64,
    /// Ticks run.
    pub ticks: u64,
    /// Mode.
    pub mode: Mode,
    /// Suspension law in the loop.
    pub law: SuspController,
    /// Latched faults.
    pub faults: Faults,
    /// Active conditions: interface down.
    pub link_down: bool,
    /// Active conditions: bus-off.
    pub bus_off: bool,
    /// Active conditions: error-passive.
    pub error_passive: bool,
    /// Active conditions: lockstep SYNC lost.
    pub sync_lost: bool,
    /// Deadline overruns.
    pub overruns: u64,
    /// Last SYNC step answered.
    pub sync_step: u32,
    /// Per input.
    pub inputs: [InputStatus; Input::COUNT],
    /// Frame counters.
    pub frames: FrameCounters,
    /// Wake-up latency (actual − planned start).
    pub wake: Histogram,
    /// Compute time (start of tick → last frame sent).
    pub compute: Histogram,
    /// Sensor → command latency.
    pub sensor_to_command: Histogram,
    /// Last commanded forces, N.
    pub force_n: [f64; 4],
}

/// State shared with the non-real-time side through atomics only.
#[derive(Debug, Default)]
pub struct Shared {
    /// Ticks run (the watchdog checks that it moves).
    pub ticks: AtomicU64,
    /// Loop time of the last tick, ns.
    pub last_tick_ns: AtomicU64,
    /// Current mode (raw DBC value).
    pub mode: AtomicU8,
    /// All required inputs have been valid at least once (for `READY=1`).
    pub inputs_valid: AtomicBool,
    /// The loop thread has finished.
    pub finished: AtomicBool,
}

impl Shared {
    /// The current mode.
    #[must_use]
    pub fn mode(&self) -> Mode {
        Mode::from_raw(u64::from(self.mode.load(Ordering::Relaxed))).unwrap_or(Mode::Init)
    }
}

/// One tick as recorded to file.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickRecord {
    /// Tick index.
    pub tick: u64,
    /// Planned start, ns.
    pub planned_ns: u64,
    /// Wake-up latency, ns.
    pub wake_ns: u64,
    /// Compute time, ns.
    pub compute_ns: u64,
    /// SYNC step (can-sync), else 0.
    pub sync_step: u32,
    /// Mode (raw).
    pub mode: u8,
    /// Suspension law (raw).
    pub law: u8,
    /// Validity bit mask over [`Input`].
    pub valid_mask: u16,
    /// Latched faults.
    pub faults: u16,
    /// Heave acceleration used, m/s².
    pub heave_accel: f64,
    /// Ride heights used, m.
    pub ride_height_m: [f64; 4],
    /// Estimated body velocity per corner, m/s.
    pub body_vel: [f64; 4],
    /// Estimated wheel velocity per corner, m/s.
    pub wheel_vel: [f64; 4],
    /// Force commands sent, N.
    pub force_n: [f64; 4],
    /// Valve commands sent.
    pub valve: [f64; 4],
    /// ABS pressure commands, kPa.
    pub abs_kpa: [f64; 4],
}

impl TickRecord {
    /// CSV header of [`TickRecord::write_csv`].
    pub const CSV_HEADER: &'static str = "tick,planned_ns,wake_ns,compute_ns,sync_step,mode,law,\
        valid_mask,faults,heave_accel,rh_fl,rh_fr,rh_rl,rh_rr,zs_fl,zs_fr,zs_rl,zs_rr,zu_fl,zu_fr,\
        zu_rl,zu_rr,f_fl,f_fr,f_rl,f_rr,v_fl,v_fr,v_rl,v_rr,p_fl,p_fr,p_rl,p_rr";

    /// One CSV line (off the real-time thread).
    ///
    /// # Errors
    /// The writer's.
    pub fn write_csv(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        write!(
            w,
            "{},{},{},{},{},{},{},{},{},{}",
            self.tick,
            self.planned_ns,
            self.wake_ns,
            self.compute_ns,
            self.sync_step,
            self.mode,
            self.law,
            self.valid_mask,
            self.faults,
            self.heave_accel
        )?;
        for arr in [
            &self.ride_height_m,
            &self.body_vel,
            &self.wheel_vel,
            &self.force_n,
            &self.valve,
            &self.abs_kpa,
        ] {
            for v in arr {
                write!(w, ",{v}")?;
            }
        }
        writeln!(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_monotonic_and_cover_the_range() {
        let mut last = 0;
        for v in (0..5_000_000u64).step_by(997) {
            let b = bucket(v);
            assert!(b >= last, "bucket decreased at {v}");
            assert!(b < BUCKETS);
            assert!(
                bucket_upper(b) > v,
                "upper edge of bucket {b} not above {v}"
            );
            last = b;
        }
        assert!(bucket(u64::MAX) < BUCKETS);
    }

    #[test]
    fn quantiles_match_a_sorted_reference_within_the_bucket_resolution() {
        let mut h = Histogram::new();
        let mut values: Vec<u64> = (1..=10_000u64).map(|i| i * 37 % 100_003 + 50).collect();
        for &v in &values {
            h.record(v);
        }
        values.sort_unstable();
        for q in [0.5, 0.9, 0.99] {
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                clippy::cast_precision_loss
            )]
            let exact = values[((q * values.len() as f64).ceil() as usize) - 1];
            let got = h.quantile(q);
            #[allow(clippy::cast_precision_loss)]
            let rel = (got as f64 - exact as f64) / exact as f64;
            assert!((0.0..=0.07).contains(&rel), "q{q}: {got} vs exact {exact}");
        }
        assert_eq!(h.max_ns, *values.last().unwrap());
        assert_eq!(h.quantile(1.0), h.max_ns);
    }
}
