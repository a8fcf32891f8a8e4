//! The PID slip ABS through the daemon path: the daemon's own engine (E2E, mailbox,
//! supervisor, law, safety gate, ABS_CMD every second 2 ms tick) in the closed loop with the
//! virtual ECU, frame for frame as over vcan in lockstep (`chassisd-sim`, `inproc::run`), on
//! seed 000's Table 4 stops with the demo's daemon configuration (`configs/daemon/demo.toml`).
//!
//! The gains must meet the same bounds here as in-process (report/tests/abs_surfaces.rs):
//! within 1.10 × v0²/(2·μp·g) and no wheel locked for more than 100 ms above 2 m/s. The
//! check can fail: the configuration before the law knew of the gate's 200 kPa/ms slew
//! (kp 6000, ki 100 000, rate limit only in the gate) locks a front wheel for ≈ 0.3 s on wet
//! asphalt on this path, and the test asserts that it does.

use std::path::{Path, PathBuf};

use chassisd::Config;
use chassisd::inproc::{self, InprocRun, Options};
use chassisd::telemetry::Fault;
use plant::scenario::{BrakingSummary, Scenario};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `configs/daemon/demo.toml` without the check that its CAN interface exists here.
fn demo_config() -> Config {
    let path = root().join("configs/daemon/demo.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("check_interface = true", "check_interface = false");
    Config::from_toml(&text, &path).unwrap()
}

fn stop(config: &Config, surface: &str) -> (InprocRun, BrakingSummary) {
    let sc =
        Scenario::load(root().join(format!("configs/scenarios/seed000_braking_{surface}.toml")))
            .unwrap();
    let run = inproc::run(config, &sc, Options::default(), "ABS (PID slip control)").unwrap();
    let b = run.result.metrics.braking.clone().expect("a braking run");
    (run, b)
}

fn longest_lock(b: &BrakingSummary) -> f64 {
    b.lock_time_s.iter().copied().fold(0.0, f64::max)
}

fn ratio(b: &BrakingSummary) -> f64 {
    b.stopping_distance_m / b.distance_floor_m
}

/// The ABS's commands never needed the gate: the law's own rate limit is within the gate's.
fn abs_never_clamped(run: &InprocRun) -> bool {
    !run.faults.has(Fault::SafetyClamp)
}

#[test]
fn the_pid_abs_stops_a_wet_asphalt_car_within_the_bound_through_the_daemon() {
    let cfg = demo_config();
    let (run, b) = stop(&cfg, "wet_asphalt");
    println!(
        "wet_asphalt daemon path: {:.2} m ({:.3}× the floor {:.2} m), longest lock {:.3} s, faults {:?}",
        b.stopping_distance_m,
        ratio(&b),
        b.distance_floor_m,
        longest_lock(&b),
        run.faults.names()
    );
    assert!(ratio(&b) <= 1.10, "{:.3}× the floor", ratio(&b));
    // As reached (1.038×), with a small margin.
    assert!(ratio(&b) <= 1.045, "{:.3}× the floor", ratio(&b));
    assert!(longest_lock(&b) <= 0.1, "locked {:?}", b.lock_time_s);
    assert!(abs_never_clamped(&run), "{:?}", run.faults.names());

    // The configuration before: the rate limit only in the safety gate, the old gains. The
    // same check fails on it.
    let mut old = cfg.clone();
    let pid = old
        .abs
        .pid
        .as_mut()
        .expect("demo.toml runs the PID slip ABS");
    pid.pressure_rate_kpa_per_s = 0.0;
    pid.pid.kp = 6000.0;
    pid.pid.ki = 100_000.0;
    let (_, o) = stop(&old, "wet_asphalt");
    println!(
        "wet_asphalt daemon path, previous tuning: {:.2} m ({:.3}×), longest lock {:.3} s",
        o.stopping_distance_m,
        ratio(&o),
        longest_lock(&o)
    );
    assert!(
        longest_lock(&o) > 0.1 || ratio(&o) > 1.10,
        "the previous tuning passes: {:.3}×, lock {:?}",
        ratio(&o),
        o.lock_time_s
    );
}

#[test]
fn the_same_gains_meet_the_bound_on_every_surface_through_the_daemon() {
    let cfg = demo_config();
    for s in ["dry_asphalt", "wet_earth", "snow"] {
        let (run, b) = stop(&cfg, s);
        println!(
            "{s:<12} daemon path: {:.2} m ({:.3}×), longest lock {:.3} s",
            b.stopping_distance_m,
            ratio(&b),
            longest_lock(&b)
        );
        assert!(ratio(&b) <= 1.10, "{s}: {:.3}× the floor", ratio(&b));
        assert!(longest_lock(&b) <= 0.1, "{s}: locked {:?}", b.lock_time_s);
        assert!(abs_never_clamped(&run), "{s}: {:?}", run.faults.names());
    }
}
