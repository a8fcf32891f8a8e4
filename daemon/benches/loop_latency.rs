//! Loop timing benchmark: the real runner (`run_monotonic`: absolute deadlines with
//! `clock_nanosleep`, `SCHED_FIFO`, `mlockall`) ticking the real engine against an in-memory
//! plant, beside `cyclictest` at the same interval and priority, on the same machine.
//!
//! The loop's wake-up latency is the quantity cyclictest measures: the time read right after
//! `clock_nanosleep(TIMER_ABSTIME)` returns minus the programmed deadline. Besides the loop's
//! own histogram (6.25 % buckets, upper edges), the bench keeps every tick's exact value (a
//! preallocated buffer the loop's sink fills) and compares those quantiles with cyclictest's
//! (1 µs buckets).
//!
//! On a shared machine one comparison says little, so the bench runs several rounds and a
//! control round: two cyclictests side by side, which shows how far two identical measurements
//! differ on this machine. Prints each round and writes everything to
//! `target/bench/loop_latency.json`.
//!
//! `cargo bench -p chassisd --bench loop_latency` (as root for SCHED_FIFO; `rt-tests` for
//! `cyclictest`). Environment: `CHASSISD_BENCH_SECS` per round (default 10),
//! `CHASSISD_BENCH_ROUNDS` (default 3), `CHASSISD_BENCH_RATE_HZ` (default 500),
//! `CHASSISD_BENCH_PRIO` (default 80), `CHASSISD_BENCH_CONTROL` (default 1: one control round;
//! 0: none), `CHASSISD_BENCH_ALONE=1` (the loop without cyclictest beside it),
//! `CHASSISD_BENCH_BARE=1` (diagnostic: the runner's clock and thread set-up with no tick
//! between the sleeps).

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use chassisd::Config;
use chassisd::clock::{Clock, MonotonicClock};
use chassisd::config::RealtimeConfig;
use chassisd::engine::{Engine, Sink};
use chassisd::io::SimTransport;
use chassisd::rt::{LoopIo, apply_realtime, run_monotonic};
use chassisd::telemetry::{Event, Shared, TickRecord};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn config(rate: u64) -> Config {
    let text = format!(
        r#"
[can]
interface = "none"
bitrate = 1000000
check_interface = false
[loop]
rate_hz = {rate}
clock = "monotonic"
[vehicle]
file = "../vehicles/seed001_full.toml"
[suspension]
law = "skyhook"
skyhook_file = "../controllers/skyhook_active.toml"
[supervisor]
arm_ms = 10
[limits]
force_max_n = 3000.0
force_slew_n_per_ms = 500.0
"#
    );
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/daemon/bench.toml");
    Config::from_toml(&text, &source).expect("bench configuration")
}

/// cyclictest's latency histogram (µs buckets) → (p50, p99, max) in µs.
fn cyclictest_quantiles(out: &str) -> Option<(u64, u64, u64, u64)> {
    let mut hist = Vec::new();
    let mut max = None;
    for line in out.lines() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("# Max Latencies:") {
            max = rest.split_whitespace().next().and_then(|v| v.parse().ok());
        }
        if t.starts_with('#') || t.is_empty() {
            continue;
        }
        let mut parts = t.split_whitespace();
        if let (Some(b), Some(c)) = (parts.next(), parts.next())
            && let (Ok(b), Ok(c)) = (b.parse::<u64>(), c.parse::<u64>())
        {
            hist.push((b, c));
        }
    }
    let total: u64 = hist.iter().map(|h| h.1).sum();
    if total == 0 {
        return None;
    }
    let q = |p: f64| {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let rank = (p * total as f64).ceil() as u64;
        let mut seen = 0;
        for &(b, c) in &hist {
            seen += c;
            if seen >= rank {
                return b;
            }
        }
        hist.last().map_or(0, |h| h.0)
    };
    Some((q(0.5), q(0.99), max.unwrap_or(0), total))
}

fn us(ns: u64) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let v = ns as f64 / 1000.0;
    v
}

/// The loop's sink for the bench: every tick's wake-up latency, into a buffer allocated
/// before the loop starts (never grown inside it).
struct WakeSink {
    wakes: Vec<u64>,
}

impl Sink for WakeSink {
    fn event(&mut self, _e: Event) {}
    fn record(&mut self, r: &TickRecord) {
        if self.wakes.len() < self.wakes.capacity() {
            self.wakes.push(r.wake_ns);
        }
    }
}

/// Exact quantiles (same rank rule as cyclictest's histogram: the ceil(p·n)-th sample).
fn exact(samples: &mut [u64]) -> serde_json::Value {
    samples.sort_unstable();
    let n = samples.len();
    let q = |p: f64| {
        if n == 0 {
            return 0.0;
        }
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let rank = ((p * n as f64).ceil() as usize).clamp(1, n);
        us(samples[rank - 1])
    };
    serde_json::json!({"count": n, "p50_us": q(0.5), "p99_us": q(0.99), "max_us": q(1.0)})
}

fn cyclictest(prio: u64, interval_us: u64, loops: u64) -> std::io::Result<std::process::Child> {
    Command::new("cyclictest")
        .args(["-q", "-m", "-t1", "-h", "10000"])
        .arg(format!("-p{prio}"))
        .arg(format!("-i{interval_us}"))
        .arg(format!("-l{loops}"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
}

fn cyclictest_result(child: std::io::Result<std::process::Child>) -> Option<serde_json::Value> {
    let out = child.ok()?.wait_with_output().ok()?;
    let (p50, p99, max, n) = cyclictest_quantiles(&String::from_utf8_lossy(&out.stdout))?;
    Some(serde_json::json!({"samples": n, "p50_us": p50, "p99_us": p99, "max_us": max}))
}

fn ratio(a: f64, b: Option<f64>) -> Option<f64> {
    b.filter(|b| *b > 0.0).map(|b| a / b)
}

/// One round: the real runner and cyclictest side by side for `secs`.
fn round(secs: u64, rate: u64, prio: u64, rt: RealtimeConfig) -> (serde_json::Value, Vec<String>) {
    let interval_us = 1_000_000 / rate;
    let loops = secs * rate;
    let cfg = config(rate);
    // CHASSISD_BENCH_ALONE=1: the loop without cyclictest beside it (to separate the two
    // measurements' interaction from the loop's own latency).
    let cyclic = if env_u64("CHASSISD_BENCH_ALONE", 0) == 0 {
        cyclictest(prio, interval_us, loops)
    } else {
        Err(std::io::Error::other("not run"))
    };
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    #[allow(clippy::cast_possible_truncation)]
    let capacity = (loops + rate) as usize;
    let period_ns = 1_000_000_000 / rate;
    let loop_thread = std::thread::spawn(move || {
        let report = apply_realtime(&rt);
        let mut engine = Engine::new(&cfg).expect("engine");
        let mut transport = SimTransport::monotonic();
        let mut io = LoopIo {
            sink: WakeSink {
                wakes: Vec::with_capacity(capacity),
            },
            snapshots: None,
            snapshot_every: 1_000_000,
            shared: Arc::new(Shared::default()),
            stop: stop2,
            sync_timeout_ns: 20_000_000,
        };
        if env_u64("CHASSISD_BENCH_BARE", 0) == 0 {
            run_monotonic(&mut engine, &mut transport, &MonotonicClock, &mut io);
        } else {
            // Diagnostic: the same clock and thread set-up with no tick in between, to tell
            // the wake-up path from the effect of the tick's work on it.
            let clock = MonotonicClock;
            let mut next = clock.now_ns() + period_ns;
            while !io.stop.load(Ordering::Acquire) && io.sink.wakes.len() < capacity {
                clock.sleep_until(next);
                let start = clock.now_ns();
                io.sink.wakes.push(start.saturating_sub(next));
                next += period_ns;
            }
        }
        (report, engine.snapshot(), io.sink.wakes)
    });
    std::thread::sleep(Duration::from_secs(secs));
    stop.store(true, Ordering::Release);
    let (report, snap, mut wakes) = loop_thread.join().expect("loop thread");
    let cyc = cyclictest_result(cyclic);
    let w = exact(&mut wakes);
    let r = ratio(
        w["p99_us"].as_f64().unwrap_or(0.0),
        cyc.as_ref().and_then(|c| c["p99_us"].as_f64()),
    );
    let json = serde_json::json!({
        "chassisd": {
            "wake_latency": snap.wake.summary(),
            "wake_exact": w,
            "compute_time": snap.compute.summary(),
            "overruns": snap.overruns,
            "ticks": snap.ticks,
        },
        "cyclictest": cyc,
        "p99_ratio": r,
    });
    (json, report.problems())
}

/// The control: two cyclictests side by side, same interval and priority.
fn control(secs: u64, rate: u64, prio: u64) -> serde_json::Value {
    let interval_us = 1_000_000 / rate;
    let a = cyclictest(prio, interval_us, secs * rate);
    let b = cyclictest(prio, interval_us, secs * rate);
    let (a, b) = (cyclictest_result(a), cyclictest_result(b));
    let r = ratio(
        a.as_ref().and_then(|c| c["p99_us"].as_f64()).unwrap_or(0.0),
        b.as_ref().and_then(|c| c["p99_us"].as_f64()),
    );
    serde_json::json!({"a": a, "b": b, "p99_ratio": r})
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else to parse.
    let secs = env_u64("CHASSISD_BENCH_SECS", 10);
    let rounds = env_u64("CHASSISD_BENCH_ROUNDS", 3).max(1);
    let rate = env_u64("CHASSISD_BENCH_RATE_HZ", 500);
    let prio = env_u64("CHASSISD_BENCH_PRIO", 80);
    let with_control = env_u64("CHASSISD_BENCH_CONTROL", 1) != 0;
    let interval_us = 1_000_000 / rate;
    #[allow(clippy::cast_possible_truncation)]
    let rt = RealtimeConfig {
        enabled: true,
        priority: prio as u8,
        cpu: None,
        lock_memory: true,
        cpu_dma_latency: true,
    };
    println!(
        "loop timing at {rate} Hz ({interval_us} us), {rounds} x {secs} s, SCHED_FIFO priority {prio}"
    );
    println!(
        "  {:<8} {:>22} {:>22} {:>14} {:>8} {:>8}",
        "round",
        "chassisd p50/p99/max",
        "cyclictest p50/p99/max",
        "compute p99",
        "ratio",
        "overruns"
    );
    let mut all = Vec::new();
    let mut problems = Vec::new();
    let mut ratios = Vec::new();
    for i in 0..rounds {
        let (r, p) = round(secs, rate, prio, rt);
        problems = p;
        let w = &r["chassisd"]["wake_exact"];
        let c = &r["cyclictest"];
        let cell = |v: &serde_json::Value| {
            if v.is_null() {
                "not run".to_string()
            } else {
                format!(
                    "{:.0}/{:.0}/{:.0}",
                    v["p50_us"].as_f64().unwrap_or(0.0),
                    v["p99_us"].as_f64().unwrap_or(0.0),
                    v["max_us"].as_f64().unwrap_or(0.0)
                )
            }
        };
        println!(
            "  {:<8} {:>22} {:>22} {:>11.1} us {:>8} {:>8}",
            i + 1,
            cell(w),
            cell(c),
            r["chassisd"]["compute_time"]["p99_us"]
                .as_f64()
                .unwrap_or(0.0),
            r["p99_ratio"]
                .as_f64()
                .map_or("-".into(), |x| format!("{x:.2}")),
            r["chassisd"]["overruns"]
        );
        if let Some(x) = r["p99_ratio"].as_f64() {
            ratios.push(x);
        }
        all.push(r);
    }
    if !problems.is_empty() {
        println!("  real time NOT granted: {}", problems.join("; "));
    }
    let control = with_control.then(|| control(secs, rate, prio));
    if let Some(c) = &control {
        println!(
            "  control: two cyclictests side by side, p99 {} vs {} us (ratio {})",
            c["a"]["p99_us"],
            c["b"]["p99_us"],
            c["p99_ratio"]
                .as_f64()
                .map_or("-".into(), |x| format!("{x:.2}"))
        );
    }
    ratios.sort_by(f64::total_cmp);
    let median = (!ratios.is_empty()).then(|| ratios[ratios.len() / 2]);
    if let Some(m) = median {
        println!(
            "  p99 ratio chassisd / cyclictest: median {m:.2}, range {:.2}..{:.2}",
            ratios[0],
            ratios[ratios.len() - 1]
        );
    }

    let json = serde_json::json!({
        "rate_hz": rate,
        "seconds": secs,
        "rounds": all,
        "priority": prio,
        "realtime_problems": problems,
        "control": control,
        "p99_ratio_median": median,
        "p99_ratio_min": ratios.first(),
        "p99_ratio_max": ratios.last(),
    });
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(
        dir.join("loop_latency.json"),
        serde_json::to_string_pretty(&json).unwrap_or_default(),
    );
}
