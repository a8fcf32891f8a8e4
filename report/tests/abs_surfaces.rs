//! ABS closed loop on the four surfaces of seed 000 Table 4 (measured; asserts below): the PID
//! slip ABS of `configs/controllers/abs_pid_seed000.toml` must stop within
//! 1.10 × v0²/(2·μp·g) with no wheel locked for more than 100 ms above 2 m/s, and within the
//! figures it reaches (1.089 / 1.040 / 1.004 / 0.952 × on dry asphalt / wet asphalt / wet
//! earth / snow, each asserted with a 0.006 margin); the rule-based baseline must beat locked
//! wheels at 21.6 and 15 m/s with and without 0.5 rad/s of wheel-speed noise, with no wheel
//! locked for more than 100 ms, and stop within its own figures. No stop may beat the physics: the floor
//! with rolling resistance and drag is integrated here independently of the report's closed
//! form. The ABS command reaches the plant as ABS_CMD does over the bus (every second 2 ms
//! tick), so these are the stops the daemon path makes too (daemon/tests/abs_daemon_path.rs).
//!
//! On dry asphalt most of the remaining 9 % is not the ABS's: with an instant pedal instead of
//! the scenario's 0.2 s ramp (the ABS never exceeds the driver's demand) the same gains stop
//! in 1.03×, and braking moves load to the front tires, whose peak μ falls with load (seed 000
//! eq 30's D), so the four tires together reach ≈ 0.82 g, not 0.85.

use std::path::Path;

use plant::models::{AirBrakingCar, SpringKind};
use plant::params::VehicleParams;
use plant::scenario::{ControlLaw, Passive, Scenario, run};
use report::laws::{AbsPidLaw, RuleAbsLaw};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// Shortest stop at the surface's peak μ plus rolling resistance and drag (seed 000 eqs
/// 36–41), by integrating `v̇ = −((μ + fr(v))·g + ½ρCdAf·v²/m)` in distance with RK4.
fn resisted_floor_m(sc: &Scenario) -> f64 {
    let VehicleParams::FullAirBraking(p) = &sc.vehicle else {
        panic!("a braking car")
    };
    let car = AirBrakingCar::new(p, SpringKind::Air).unwrap();
    let mu = sc.peak_mu().unwrap();
    let r = &p.resistance;
    let g = p.gravity_mps2;
    let m = car.total_mass_kg();
    let k = 0.5 * r.air_density_kg_per_m3 * r.drag_coefficient * car.frontal_area_m2() / m;
    let decel = |v: f64| {
        let kmh = v * 3.6;
        (mu + r.rolling_base + r.rolling_per_kmh2 * kmh * kmh) * g + k * v * v
    };
    // dx/dv = v / decel(v), from v0 down to 0.
    let v0 = sc.file.braking.unwrap().initial_speed_mps;
    let n = 20_000;
    let h = v0 / f64::from(n);
    let f = |v: f64| v / decel(v);
    let mut x = 0.0;
    for i in 0..n {
        let v = f64::from(i) * h;
        x += h / 6.0 * (f(v) + 4.0 * f(v + 0.5 * h) + f(v + h));
    }
    x
}

/// The PID ABS's stop on each surface as reached (`stopping distance / (v0²/(2·μp·g))`).
const PID_REACHED: [(&str, f64); 4] = [
    ("dry_asphalt", 1.089),
    ("wet_asphalt", 1.040),
    ("wet_earth", 1.004),
    ("snow", 0.952),
];

#[test]
fn abs_stops_on_every_surface() {
    println!(
        "surface       passive    ABS PID                        ABS rule-based                 v²/(2μg)  with drag"
    );
    for (s, reached) in PID_REACHED {
        let sc = Scenario::load(root().join(format!("configs/scenarios/seed000_braking_{s}.toml")))
            .unwrap();
        let p = run(&sc, &mut Passive).unwrap().metrics.braking.unwrap();
        let mut pid: Box<dyn ControlLaw> = Box::new(
            AbsPidLaw::new(
                &root().join("configs/controllers/abs_pid_seed000.toml"),
                &sc.vehicle,
            )
            .unwrap(),
        );
        let a = run(&sc, pid.as_mut()).unwrap().metrics.braking.unwrap();
        let mut rule: Box<dyn ControlLaw> = Box::new(
            RuleAbsLaw::new(
                &root().join("configs/controllers/abs_rule_based.toml"),
                &sc.vehicle,
            )
            .unwrap(),
        );
        let r = run(&sc, rule.as_mut()).unwrap().metrics.braking.unwrap();
        let floor = resisted_floor_m(&sc);
        println!(
            "{s:<13} {:6.1} m   {:6.1} m ({:.3}×, lock {:.2} s)   {:6.1} m ({:.3}×, lock {:.2} s)   {:6.1} m  {:6.1} m",
            p.stopping_distance_m,
            a.stopping_distance_m,
            a.stopping_distance_m / a.distance_floor_m,
            lock(&a.lock_time_s),
            r.stopping_distance_m,
            r.stopping_distance_m / r.distance_floor_m,
            lock(&r.lock_time_s),
            a.distance_floor_m,
            floor
        );
        assert!(floor < a.distance_floor_m && floor > 0.9 * a.distance_floor_m);
        for (name, m) in [("passive", &p), ("PID", &a), ("rule-based", &r)] {
            assert!(
                m.stopping_distance_m >= floor,
                "{s} {name}: {} m is below the physical floor {floor} m",
                m.stopping_distance_m
            );
        }
        for (name, m) in [("PID", &a), ("rule-based", &r)] {
            assert!(
                m.stopping_distance_m < p.stopping_distance_m,
                "{s} {name}: no better than locking the wheels"
            );
        }
        assert!(
            a.stopping_distance_m <= 1.10 * a.distance_floor_m,
            "{s}: PID ABS stops in {:.3}× v²/(2μg)",
            a.stopping_distance_m / a.distance_floor_m
        );
        assert!(
            a.stopping_distance_m <= (reached + 0.006) * a.distance_floor_m,
            "{s}: PID ABS stops in {:.3}× v²/(2μg), reached {reached}×",
            a.stopping_distance_m / a.distance_floor_m
        );
        assert!(
            lock(&a.lock_time_s) <= 0.1,
            "{s}: PID ABS locked a wheel for {:.2} s",
            lock(&a.lock_time_s)
        );
    }
}

fn lock(l: &[f64]) -> f64 {
    l.iter().copied().fold(0.0, f64::max)
}

/// The rule-based ABS's stops from 21.6 m/s with exact wheel speeds as reached
/// (`configs/controllers/abs_rule_based.toml`), × v0²/(2·μp·g).
const RULE_REACHED: [(&str, f64); 4] = [
    ("dry_asphalt", 1.141),
    ("wet_asphalt", 1.083),
    ("wet_earth", 1.063),
    ("snow", 1.060),
];

/// Seed 000's stop on `surface` from `v0`, with the sweep's noisy wheel-speed sensor
/// (0.5 rad/s white noise on every wheel) or exact wheel speeds.
fn stop_scenario(surface: &str, v0: f64, noisy: bool) -> Scenario {
    let mut sc =
        Scenario::load(root().join(format!("configs/scenarios/seed000_braking_{surface}.toml")))
            .unwrap();
    sc.file.braking.as_mut().unwrap().initial_speed_mps = v0;
    if noisy {
        sc.file.sensors.wheel_speed.noise_std = 0.5;
        sc.file.sensors.seed = 11;
    }
    sc
}

/// Every stop of the rule-based ABS in `config` at 21.6 and 15 m/s on the four surfaces,
/// with and without wheel-speed noise: (what, stop ÷ locked wheels' stop, longest lock, stop ÷
/// v0²/(2·μp·g)).
fn rule_based_stops(config: &Path) -> Vec<(String, f64, f64, f64)> {
    let mut out = Vec::new();
    for (s, _) in RULE_REACHED {
        for v0 in [21.6, 15.0] {
            let locked = run(&stop_scenario(s, v0, false), &mut Passive)
                .unwrap()
                .metrics
                .braking
                .unwrap();
            for noisy in [false, true] {
                let sc = stop_scenario(s, v0, noisy);
                let mut rule = RuleAbsLaw::new(config, &sc.vehicle).unwrap();
                let what = format!("{s} {v0} m/s{}", if noisy { " noisy" } else { "" });
                let r = run(&sc, &mut rule)
                    .unwrap_or_else(|e| panic!("{what}: the rule-based ABS does not stop: {e}"))
                    .metrics
                    .braking
                    .unwrap();
                out.push((
                    what,
                    r.stopping_distance_m / locked.stopping_distance_m,
                    lock(&r.lock_time_s),
                    r.stopping_distance_m / r.distance_floor_m,
                ));
            }
        }
    }
    out
}

#[test]
fn rule_based_abs_beats_locked_wheels_with_and_without_wheel_speed_noise() {
    let shipped = root().join("configs/controllers/abs_rule_based.toml");
    let stops = rule_based_stops(&shipped);
    for (what, vs_locked, locked_s, ratio) in &stops {
        println!(
            "{what:<26} {ratio:.3}× v²/(2μg), {vs_locked:.3}× the locked wheels' stop, lock {locked_s:.3} s"
        );
    }
    for (what, vs_locked, locked_s, _) in &stops {
        // (a) shorter than with locked wheels; (b) no wheel locked for 100 ms above 2 m/s (the
        // lock time is the total per wheel, so no single lock is longer either).
        assert!(
            *vs_locked < 1.0,
            "{what}: {vs_locked:.3}× the locked wheels' stop"
        );
        assert!(*locked_s <= 0.1, "{what}: a wheel locked {locked_s:.3} s");
    }
    // (c) as reached without noise from 21.6 m/s, with a small margin.
    for (s, reached) in RULE_REACHED {
        let (_, _, _, ratio) = stops
            .iter()
            .find(|(w, ..)| *w == format!("{s} 21.6 m/s"))
            .unwrap();
        assert!(
            *ratio <= reached + 0.006,
            "{s}: {ratio:.3}× v²/(2μg), reached {reached}×"
        );
    }

    // The same check fails on the cycle without the memory of the release pressure (the
    // re-build slow from the start, as before): on wet asphalt from 15 m/s it stops longer
    // than with locked wheels.
    let text = std::fs::read_to_string(&shipped).unwrap();
    assert!(text.contains("\nrebuild_fraction = "));
    let plain: String = text
        .lines()
        .map(|l| {
            if l.starts_with("rebuild_fraction") {
                "rebuild_fraction = 0.0"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("abs-rule-plain");
    std::fs::create_dir_all(&dir).unwrap();
    let plain_path = dir.join("abs_rule_based.toml");
    std::fs::write(&plain_path, plain).unwrap();
    let worst = rule_based_stops(&plain_path)
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    println!(
        "without the rebuild memory, worst: {} {:.3}×",
        worst.0, worst.1
    );
    assert!(worst.1 >= 1.0, "the plain cycle passes: {worst:?}");
}

#[test]
fn an_abs_parameter_out_of_range_is_refused_naming_the_file_and_the_parameter() {
    let sc = stop_scenario("dry_asphalt", 21.6, false);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("abs-bad-param");
    std::fs::create_dir_all(&dir).unwrap();
    for (file, key, bad) in [
        ("abs_rule_based.toml", "release_rate_kpa_per_s", "-1.0"),
        ("abs_pid_seed000.toml", "identify_slip", "0.3"),
    ] {
        let text = std::fs::read_to_string(root().join("configs/controllers").join(file)).unwrap();
        let edited: Vec<String> = text
            .lines()
            .map(|l| {
                if l.starts_with(&format!("{key} = ")) {
                    format!("{key} = {bad}")
                } else {
                    l.to_string()
                }
            })
            .collect();
        assert_ne!(edited.join("\n"), text.trim_end(), "{file} has no {key}");
        let path = dir.join(file);
        std::fs::write(&path, edited.join("\n")).unwrap();
        let err = if file.starts_with("abs_rule") {
            RuleAbsLaw::new(&path, &sc.vehicle).map(|_| ())
        } else {
            AbsPidLaw::new(&path, &sc.vehicle).map(|_| ())
        }
        .unwrap_err()
        .to_string();
        assert!(
            err.contains(&path.display().to_string()) && err.contains(key),
            "{err}"
        );
    }
}
