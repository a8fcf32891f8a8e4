//! Road shapes, delays and amplitudes against the seeds' formulas, written out here
//! independently, at sample points; configuration parsing and validation.

use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use plant::road::{Profile, Road, RoadConfig, RoadError, RoadSample, Wheel};

/// Any wheelbase: the rear delay must come out as wheelbase / speed whatever it is.
const WHEELBASE_M: f64 = 2.5;
const SAMPLE_RATE_HZ: f64 = 1000.0;

fn roads_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/roads")
}

fn load(name: &str) -> RoadConfig {
    RoadConfig::load(&roads_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn times(duration_s: f64) -> impl Iterator<Item = f64> {
    (0..=(duration_s * SAMPLE_RATE_HZ) as usize).map(|k| k as f64 / SAMPLE_RATE_HZ)
}

#[test]
fn every_road_config_parses_and_builds() {
    let mut count = 0;
    for entry in std::fs::read_dir(roads_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let cfg = RoadConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            Road::new(&cfg, WHEELBASE_M, 1).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            // Round trip through TOML keeps the configuration.
            let text = toml::to_string(&cfg).unwrap();
            assert_eq!(
                RoadConfig::from_toml_str(&text).unwrap(),
                cfg,
                "{}",
                path.display()
            );
            count += 1;
        }
    }
    assert!(count >= 11, "only {count} road configs found");
}

#[test]
fn seed000_bump_shape_amplitudes_and_rear_delay() {
    let cfg = load("seed000_bump.toml");
    let Profile::CosineBump(p) = cfg.profile else {
        panic!("seed000_bump is not a cosine bump")
    };
    let ux = cfg.speed.mps();
    assert_abs_diff_eq!(ux, 3.08 / 3.6, epsilon = 1e-15);
    let road = Road::new(&cfg, WHEELBASE_M, 0).unwrap();
    let delay = WHEELBASE_M / ux;
    assert_abs_diff_eq!(road.rear_delay_s(), delay, epsilon = 1e-12);

    // Seed 000 eq 62: x(t) = A·(1 − cos(2π·Ux·t/D)), 0 ≤ t ≤ D/Ux.
    let x = |t: f64| {
        if (0.0..=p.length_m / ux).contains(&t) {
            p.amplitude_m * (1.0 - (TAU * ux * t / p.length_m).cos())
        } else {
            0.0
        }
    };
    let xdot = |t: f64| {
        if (0.0..=p.length_m / ux).contains(&t) {
            p.amplitude_m * TAU * ux / p.length_m * (TAU * ux * t / p.length_m).sin()
        } else {
            0.0
        }
    };
    let mut rear_nonzero = 0;
    for t in times(7.0) {
        let [fl, fr, rl, rr] = road.all(t);
        assert_abs_diff_eq!(fl.z_m, x(t), epsilon = 1e-12);
        assert_abs_diff_eq!(fr.z_m, 0.5 * x(t), epsilon = 1e-12);
        assert_abs_diff_eq!(rl.z_m, x(t - delay), epsilon = 1e-12);
        assert_abs_diff_eq!(rr.z_m, 0.5 * x(t - delay), epsilon = 1e-12);
        assert_abs_diff_eq!(fl.zdot_mps, xdot(t), epsilon = 1e-10);
        assert_abs_diff_eq!(rr.zdot_mps, 0.5 * xdot(t - delay), epsilon = 1e-10);
        if rl.z_m != 0.0 {
            rear_nonzero += 1;
        }
    }
    assert!(
        rear_nonzero > 0,
        "the rear bump must fall inside the 7 s record"
    );
    // Peak 2·A at mid-bump, front then rear.
    let mid = 0.5 * p.length_m / ux;
    assert_abs_diff_eq!(
        road.at(Wheel::FrontLeft, mid).z_m,
        2.0 * p.amplitude_m,
        epsilon = 1e-12
    );
    assert_abs_diff_eq!(
        road.at(Wheel::RearLeft, mid + delay).z_m,
        2.0 * p.amplitude_m,
        epsilon = 1e-12
    );
    assert_abs_diff_eq!(
        road.at(Wheel::RearRight, mid + delay).z_m,
        p.amplitude_m,
        epsilon = 1e-12
    );
}

#[test]
fn seed001_bump_starts_at_three_seconds() {
    let cfg = load("seed001_bump.toml");
    let Profile::CosineBump(p) = cfg.profile else {
        panic!("seed001_bump is not a cosine bump")
    };
    let v = cfg.speed.mps();
    let road = Road::new(&cfg, 0.0, 0).unwrap();
    // Seed 001: zr = (A/2)·(1 − cos(2π·V·(t − 3)/L)) for 0 ≤ t − 3 ≤ L/V.
    let bump_height = 2.0 * p.amplitude_m;
    let zr = |t: f64| {
        let tau = t - 3.0;
        if (0.0..=p.length_m / v).contains(&tau) {
            bump_height / 2.0 * (1.0 - (TAU * v * tau / p.length_m).cos())
        } else {
            0.0
        }
    };
    for t in times(6.0) {
        assert_abs_diff_eq!(road.at(Wheel::FrontLeft, t).z_m, zr(t), epsilon = 1e-12);
        if t < 3.0 {
            assert_eq!(road.at(Wheel::FrontLeft, t), RoadSample::default());
        }
    }
    // Seed 001 Table 1: bump height 0.1 m.
    let peak = road.at(Wheel::FrontLeft, 3.0 + 0.5 * p.length_m / v).z_m;
    assert_abs_diff_eq!(peak, 0.1, epsilon = 1e-12);
    // Quarter car (wheelbase 0): rear identical to front.
    assert_eq!(
        road.at(Wheel::RearLeft, 3.1),
        road.at(Wheel::FrontLeft, 3.1)
    );
}

#[test]
fn seed002_sine_and_step() {
    let cfg = load("seed002_sine.toml");
    let Profile::Sine(p) = cfg.profile else {
        panic!("seed002_sine is not a sine")
    };
    let road = Road::new(&cfg, 0.0, 0).unwrap();
    for t in times(5.0) {
        let s = road.at(Wheel::FrontLeft, t);
        let w = p.angular_frequency_rad_s;
        assert_abs_diff_eq!(s.z_m, p.amplitude_m * (w * t).sin(), epsilon = 1e-12);
        assert_abs_diff_eq!(
            s.zdot_mps,
            p.amplitude_m * w * (w * t).cos(),
            epsilon = 1e-11
        );
    }

    let cfg = load("seed002_step.toml");
    let Profile::Step(p) = cfg.profile else {
        panic!("seed002_step is not a step")
    };
    assert_eq!(p.rise_s, 0.0);
    let road = Road::new(&cfg, 0.0, 0).unwrap();
    for t in times(3.0) {
        let s = road.at(Wheel::FrontLeft, t);
        let expect = if t >= p.start_s { p.height_m } else { 0.0 };
        assert_abs_diff_eq!(s.z_m, expect, epsilon = 1e-15);
        assert_eq!(s.zdot_mps, 0.0);
    }
}

#[test]
fn step_with_rise_is_a_raised_cosine() {
    let cfg = RoadConfig::from_toml_str(
        "speed = { mps = 10.0 }\n[profile]\nkind = \"step\"\nheight_m = -0.04\nstart_s = 0.2\nrise_s = 0.1\n",
    )
    .unwrap();
    let road = Road::new(&cfg, 0.0, 0).unwrap();
    for t in times(1.0) {
        let u = ((t - 0.2) / 0.1).clamp(0.0, 1.0);
        let s = road.at(Wheel::FrontLeft, t);
        assert_abs_diff_eq!(s.z_m, -0.04 * (1.0 - (PI * u).cos()) / 2.0, epsilon = 1e-12);
        let slope = if u > 0.0 && u < 1.0 {
            -0.04 * PI / 0.1 / 2.0 * (PI * u).sin()
        } else {
            0.0
        };
        assert_abs_diff_eq!(s.zdot_mps, slope, epsilon = 1e-9);
    }
}

#[test]
fn seed003_bump_is_four_centimetres_over_one_period() {
    for name in [
        "seed003_bump_0p5hz.toml",
        "seed003_bump_0p75hz.toml",
        "seed003_bump_1hz.toml",
    ] {
        let cfg = load(name);
        let Profile::CosineBumpTimed(p) = cfg.profile else {
            panic!("{name}: not a timed bump")
        };
        let road = Road::new(&cfg, 0.0, 0).unwrap();
        let omega = TAU * p.frequency_hz;
        for t in times(p.start_s + 3.0) {
            let tau = t - p.start_s;
            let expect = if (0.0..=1.0 / p.frequency_hz).contains(&tau) {
                p.amplitude_m * (1.0 - (omega * tau).cos())
            } else {
                0.0
            };
            assert_abs_diff_eq!(road.at(Wheel::FrontLeft, t).z_m, expect, epsilon = 1e-12);
        }
        // Seed 003: "a is set to 0.02 m to achieve a bump height of 4 cm" (peak at mid-period).
        let peak = road
            .at(Wheel::FrontLeft, p.start_s + 0.5 / p.frequency_hz)
            .z_m;
        assert_abs_diff_eq!(peak, 0.04, epsilon = 1e-12);
    }
}

/// Counts maximal runs of samples with `pred` true.
fn runs(values: &[f64], pred: impl Fn(f64) -> bool) -> usize {
    let mut count = 0;
    let mut inside = false;
    for &v in values {
        let now = pred(v);
        if now && !inside {
            count += 1;
        }
        inside = now;
    }
    count
}

#[test]
fn seed004_speed_bumps_and_potholes() {
    for (name, sign) in [
        ("seed004_speed_bump.toml", 1.0),
        ("seed004_pothole.toml", -1.0),
    ] {
        let cfg = load(name);
        let Profile::HalfSines(p) = cfg.profile else {
            panic!("{name}: not half-sines")
        };
        let road = Road::new(&cfg, 0.0, 0).unwrap();
        let z: Vec<f64> = times(p.start_s + 10.0 / p.frequency_hz)
            .map(|t| road.at(Wheel::FrontLeft, t).z_m)
            .collect();
        // The saturation keeps one sign only; the extreme is the sine amplitude.
        assert!(z.iter().all(|&v| v * sign >= 0.0), "{name}: wrong sign");
        let extreme = z.iter().fold(0.0f64, |m, &v| m.max(v * sign));
        assert_abs_diff_eq!(extreme, p.amplitude_m, epsilon = 1e-6);
        assert_eq!(
            runs(&z, |v| v * sign > 0.0) as u32,
            p.count.unwrap(),
            "{name}: pulses"
        );
        // Sample-point shape: sat(A·sin(2πf(t − start))).
        for (k, &zk) in z.iter().enumerate() {
            let t = k as f64 / SAMPLE_RATE_HZ;
            let tau = t - p.start_s;
            let s = p.amplitude_m * (TAU * p.frequency_hz * tau).sin();
            let inside = tau >= 0.0 && tau < f64::from(p.count.unwrap()) / p.frequency_hz;
            let expect = if !inside {
                0.0
            } else if sign > 0.0 {
                s.max(0.0)
            } else {
                s.min(0.0)
            };
            assert_abs_diff_eq!(zk, expect, epsilon = 1e-12);
        }
    }
}

/// For every profile, `zdot` is the derivative of `z`: a central difference with h = 0.1 µs at
/// 4000 pseudo-random times in 0–20 s. Only points within h of a kink (bump ends, half-sine
/// zeros, grid nodes of random tracks) may differ; they must be rare.
#[test]
fn zdot_is_the_time_derivative_of_z_for_all_profiles() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let h = 1e-7;
    for entry in std::fs::read_dir(roads_dir()).unwrap() {
        let path = entry.unwrap().path();
        let cfg = RoadConfig::load(&path).unwrap();
        if matches!(cfg.profile, Profile::Step(s) if s.rise_s == 0.0) {
            continue; // an ideal step has no derivative
        }
        let road = Road::new(&cfg, WHEELBASE_M, 3).unwrap();
        for wheel in Wheel::ALL {
            let (mut checked, mut nonzero, mut mismatched) = (0, 0, 0);
            for _ in 0..4000 {
                let t: f64 = rng.random_range(0.0..20.0);
                let fd = (road.at(wheel, t + h).z_m - road.at(wheel, t - h).z_m) / (2.0 * h);
                let zdot = road.at(wheel, t).zdot_mps;
                if (fd - zdot).abs() > 1e-6 + 1e-5 * zdot.abs() {
                    mismatched += 1;
                }
                if zdot != 0.0 {
                    nonzero += 1;
                }
                checked += 1;
            }
            assert!(
                mismatched * 200 <= checked,
                "{} {wheel:?}: {mismatched}/{checked} differ",
                path.display()
            );
            assert!(
                nonzero > 0,
                "{} {wheel:?}: zdot never non-zero",
                path.display()
            );
        }
    }
}

#[test]
fn distance_evaluation_matches_time_evaluation() {
    for name in [
        "seed000_bump.toml",
        "seed000_random.toml",
        "iso8608_class_c.toml",
        "seed003_bump_1hz.toml",
    ] {
        let cfg = load(name);
        let road = Road::new(&cfg, WHEELBASE_M, 5).unwrap();
        let v = road.speed_mps();
        for k in 0..2000 {
            let t = k as f64 * 0.0037;
            for wheel in Wheel::ALL {
                let by_time = road.at(wheel, t);
                let by_distance = road.at_distance(wheel, v * t, v);
                assert_eq!(by_time, by_distance, "{name}");
                // Half the speed over the same point: same height, half the velocity.
                let slow = road.at_distance(wheel, v * t, 0.5 * v);
                assert_eq!(slow.z_m, by_time.z_m);
                assert_abs_diff_eq!(slow.zdot_mps, 0.5 * by_time.zdot_mps, epsilon = 1e-12);
            }
        }
    }
}

#[test]
fn random_roads_are_deterministic_delayed_and_side_scaled() {
    for name in ["seed000_random.toml", "iso8608_class_c.toml"] {
        let mut cfg = load(name);
        let a = Road::new(&cfg, WHEELBASE_M, 42).unwrap();
        let b = Road::new(&cfg, WHEELBASE_M, 42).unwrap();
        let c = Road::new(&cfg, WHEELBASE_M, 43).unwrap();
        let delay = a.rear_delay_s();
        let mut differs = false;
        for k in 0..5000 {
            let t = delay + k as f64 * 0.001;
            assert_eq!(
                a.all(t),
                b.all(t),
                "{name}: same seed must give the same road"
            );
            differs |= a.at(Wheel::FrontLeft, t) != c.at(Wheel::FrontLeft, t);
            // Rear = front delayed by wheelbase / speed (same road point; rounding of v·t only).
            let front = a.at(Wheel::FrontLeft, t - delay);
            let rear = a.at(Wheel::RearLeft, t);
            assert_abs_diff_eq!(rear.z_m, front.z_m, epsilon = 1e-9);
        }
        assert!(differs, "{name}: another seed must give another road");

        // Fully correlated sides: the right track is the left one times right_gain / left_gain.
        match &mut cfg.profile {
            Profile::FirstOrderRandom(p) => p.left_right_correlation = 1.0,
            Profile::Iso8608(p) => p.left_right_correlation = 1.0,
            _ => unreachable!(),
        }
        cfg.left_gain = 1.0;
        cfg.right_gain = 0.5;
        let road = Road::new(&cfg, WHEELBASE_M, 42).unwrap();
        for k in 0..5000 {
            let [fl, fr, rl, rr] = road.all(k as f64 * 0.001);
            assert_abs_diff_eq!(fr.z_m, 0.5 * fl.z_m, epsilon = 1e-15);
            assert_abs_diff_eq!(rr.zdot_mps, 0.5 * rl.zdot_mps, epsilon = 1e-12);
        }
    }
}

#[test]
fn first_order_random_holds_its_end() {
    let cfg = load("seed000_random.toml");
    let road = Road::new(&cfg, WHEELBASE_M, 1).unwrap();
    let Profile::FirstOrderRandom(p) = cfg.profile else {
        unreachable!()
    };
    assert!(road.valid_distance_m() >= p.length_m);
    let end = road.valid_until_s();
    let a = road.at(Wheel::FrontLeft, end + 1.0);
    let b = road.at(Wheel::FrontLeft, end + 100.0);
    assert_eq!(a, b);
    assert_eq!(a.zdot_mps, 0.0);
    assert!(
        Road::new(&load("iso8608_class_c.toml"), WHEELBASE_M, 1)
            .unwrap()
            .valid_until_s()
            .is_infinite()
    );
}

fn invalid_parameter(result: Result<Road, RoadError>) -> &'static str {
    match result {
        Err(RoadError::InvalidParameter { parameter, .. }) => parameter,
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
}

#[test]
fn validation_names_the_parameter() {
    let base = load("seed000_bump.toml");
    let mut cfg = base.clone();
    cfg.speed = plant::road::Speed::Mps(0.0);
    assert_eq!(invalid_parameter(Road::new(&cfg, 2.7, 0)), "speed");
    assert_eq!(invalid_parameter(Road::new(&base, -1.0, 0)), "wheelbase_m");
    let mut cfg = base.clone();
    cfg.right_gain = f64::NAN;
    assert_eq!(invalid_parameter(Road::new(&cfg, 2.7, 0)), "right_gain");
    let mut cfg = base.clone();
    if let Profile::CosineBump(p) = &mut cfg.profile {
        p.length_m = -0.8;
    }
    assert_eq!(
        invalid_parameter(Road::new(&cfg, 2.7, 0)),
        "profile.length_m"
    );

    let mut iso = load("iso8608_class_c.toml");
    if let Profile::Iso8608(p) = &mut iso.profile {
        p.length_m = 50.0; // shorter than 1 / 0.01 cycles/m
    }
    assert_eq!(
        invalid_parameter(Road::new(&iso, 2.7, 0)),
        "profile.length_m"
    );
    if let Profile::Iso8608(p) = &mut iso.profile {
        p.length_m = 1000.0;
        p.left_right_correlation = 1.5;
    }
    assert_eq!(
        invalid_parameter(Road::new(&iso, 2.7, 0)),
        "profile.left_right_correlation"
    );
    if let Profile::Iso8608(p) = &mut iso.profile {
        p.left_right_correlation = 0.0;
        p.length_m = 1e9;
    }
    assert!(matches!(
        Road::new(&iso, 2.7, 0),
        Err(RoadError::TooManySamples {
            parameter: "profile.length_m",
            ..
        })
    ));

    let mut random = load("seed000_random.toml");
    if let Profile::FirstOrderRandom(p) = &mut random.profile {
        p.sample_spacing_m = 0.0;
    }
    assert_eq!(
        invalid_parameter(Road::new(&random, 2.7, 0)),
        "profile.sample_spacing_m"
    );
}

#[test]
fn unknown_fields_and_kinds_are_rejected() {
    let unknown_top = "speed = { mps = 1.0 }\nleft_gane = 1.0\n[profile]\nkind = \"sine\"\namplitude_m = 0.1\nangular_frequency_rad_s = 1.0\n";
    let unknown_profile = "speed = { mps = 1.0 }\n[profile]\nkind = \"sine\"\namplitude_m = 0.1\nangular_frequency_rad_s = 1.0\nphase = 2.0\n";
    let unknown_kind = "speed = { mps = 1.0 }\n[profile]\nkind = \"washboard\"\n";
    let unknown_unit = "speed = { mph = 1.0 }\n[profile]\nkind = \"step\"\nheight_m = 0.1\n";
    for (text, needle) in [
        (unknown_top, "left_gane"),
        (unknown_profile, "phase"),
        (unknown_kind, "washboard"),
        (unknown_unit, "mph"),
    ] {
        match RoadConfig::from_toml_str(text) {
            Err(RoadError::Parse(msg)) => assert!(msg.contains(needle), "{msg}"),
            other => panic!("expected a parse error for {needle}, got {other:?}"),
        }
    }
}

/// The demo road: a bump segment and an ISO 8608 segment laid end to end.
#[test]
fn sequence_lays_profiles_end_to_end_and_stays_continuous() {
    let cfg = load("demo_bump_iso_c.toml");
    let Profile::Sequence(seq) = &cfg.profile else {
        panic!("demo road is not a sequence")
    };
    let v = cfg.speed.mps();
    let road = Road::new(&cfg, WHEELBASE_M, 7).unwrap();
    let z = |s: f64| road.at_distance(Wheel::FrontLeft, s, v).z_m;

    // Outside every segment the road is flat.
    for s in [0.0, 5.0, 9.99, 30.0, 39.99, 190.0, 250.0] {
        assert_eq!(z(s), 0.0, "s = {s}");
    }
    // Inside the bump segment (past the taper) it is the bump alone, measured from the
    // segment's start: A·(1 − cos(2π·u)) with the bump starting start_s·v into the segment.
    let bump = &seq.segments[0];
    let Profile::CosineBump(b) = &bump.profile else {
        panic!("first segment is not a bump")
    };
    let bump_start = bump.from_m + b.start_s * v;
    for k in 0..=30 {
        let s = bump_start + b.length_m * f64::from(k) / 30.0;
        let u = (s - bump_start) / b.length_m;
        let expected = b.amplitude_m * (1.0 - (TAU * u).cos());
        assert_abs_diff_eq!(z(s), expected, epsilon = 1e-12);
    }
    // Inside the random segment it is that ISO 8608 track, evaluated from the segment's start;
    // the tapers take it from 0 and back to 0 without a jump.
    let iso = &seq.segments[1];
    let mid: Vec<f64> = (0..1000)
        .map(|k| z(iso.from_m + 10.0 + 0.1 * f64::from(k)))
        .collect();
    let rms = (mid.iter().map(|x| x * x).sum::<f64>() / mid.len() as f64).sqrt();
    assert!(rms > 1e-3, "random stretch RMS {rms} m");
    let ds = 1e-3;
    let mut worst_jump: f64 = 0.0;
    let mut s = 0.0;
    while s < 200.0 {
        worst_jump = worst_jump.max((z(s + ds) - z(s)).abs());
        s += ds;
    }
    // A continuous road: no step bigger than the slope allows over 1 mm.
    assert!(
        worst_jump < 2e-4,
        "largest change over 1 mm: {worst_jump} m"
    );

    // dz/dt is the time derivative of z (slope × speed), tapers included.
    for s in [
        // Off the random track's grid points, where its slope is defined.
        iso.from_m + 1.0037,
        iso.from_m + 4.0113,
        iso.to_m - 2.5071,
        bump_start + 1.0,
    ] {
        let h = 1e-5;
        let numeric = (z(s + h) - z(s - h)) / (2.0 * h) * v;
        let analytic = road.at_distance(Wheel::FrontLeft, s, v).zdot_mps;
        assert_abs_diff_eq!(analytic, numeric, epsilon = 1e-4 * (1.0 + numeric.abs()));
    }
}

#[test]
fn sequence_validation_names_the_segment_and_parameter() {
    let base = load("demo_bump_iso_c.toml");
    let segment_error = |cfg: &RoadConfig| match Road::new(cfg, 2.7, 0) {
        Err(e @ RoadError::Segment { .. }) => e.to_string(),
        other => panic!("expected a segment error, got {other:?}"),
    };
    let mut cfg = base.clone();
    if let Profile::Sequence(p) = &mut cfg.profile {
        p.segments[1].to_m = p.segments[1].from_m - 1.0;
    }
    let msg = segment_error(&cfg);
    assert!(
        msg.contains("profile.segments[1]") && msg.contains("to_m"),
        "{msg}"
    );
    let mut cfg = base.clone();
    if let Profile::Sequence(p) = &mut cfg.profile
        && let Profile::CosineBump(b) = &mut p.segments[0].profile
    {
        b.length_m = 0.0;
    }
    let msg = segment_error(&cfg);
    assert!(
        msg.contains("profile.segments[0]") && msg.contains("profile.length_m"),
        "{msg}"
    );
    let mut cfg = base.clone();
    if let Profile::Sequence(p) = &mut cfg.profile {
        let inner = p.clone();
        p.segments[0].profile = Profile::Sequence(inner);
    }
    let msg = segment_error(&cfg);
    assert!(msg.contains("do not nest"), "{msg}");
    let mut cfg = base;
    if let Profile::Sequence(p) = &mut cfg.profile {
        p.segments.clear();
    }
    assert_eq!(
        invalid_parameter(Road::new(&cfg, 2.7, 0)),
        "profile.segments"
    );
}

#[test]
fn lead_in_starts_the_road_flat_and_then_is_the_profile() {
    let with = load("iso8608_class_c.toml");
    assert!(with.lead_in_m > 0.0);
    let mut without = with.clone();
    without.lead_in_m = 0.0;
    let (a, b) = (
        Road::new(&with, WHEELBASE_M, 3).unwrap(),
        Road::new(&without, WHEELBASE_M, 3).unwrap(),
    );
    let v = with.speed.mps();
    // At rest on level ground: every wheel at height 0 and still at t = 0.
    for w in Wheel::ALL {
        assert_eq!(a.at(w, 0.0), RoadSample::default(), "{w:?}");
        assert!(b.at(Wheel::FrontLeft, 0.0).z_m.abs() > 0.0 || w != Wheel::FrontLeft);
    }
    // Past the lead-in the road is the profile itself.
    for k in 0..200 {
        let s = with.lead_in_m + 0.37 * f64::from(k);
        for w in Wheel::ALL {
            assert_eq!(
                a.at_distance(w, s + WHEELBASE_M, v),
                b.at_distance(w, s + WHEELBASE_M, v)
            );
        }
    }
    // Inside it, height and slope stay consistent (dz/dt = slope × speed).
    for s in [1.013, 4.507, 8.991] {
        let h = 1e-6;
        let z = |x: f64| a.at_distance(Wheel::FrontLeft, x, v).z_m;
        let numeric = (z(s + h) - z(s - h)) / (2.0 * h) * v;
        let analytic = a.at_distance(Wheel::FrontLeft, s, v).zdot_mps;
        assert_abs_diff_eq!(analytic, numeric, epsilon = 1e-4 * (1.0 + numeric.abs()));
        assert!(z(s).abs() <= b.at_distance(Wheel::FrontLeft, s, v).z_m.abs() + 1e-15);
    }
}
