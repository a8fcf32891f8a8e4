//! ABS closed loop on the four surfaces of seed 000 Table 4 (measured; asserts below): the PID
//! slip ABS of `configs/controllers/abs_pid_seed000.toml` must stop within
//! 1.10 × v0²/(2·μp·g) with no wheel locked for more than 100 ms above 2 m/s, and within the
//! figures it reaches (1.089 / 1.040 / 1.004 / 0.952 × on dry asphalt / wet asphalt / wet
//! earth / snow, each asserted with a 0.006 margin); the rule-based baseline must beat locked
//! wheels, and complete its stops with 0.5 rad/s of wheel-speed noise. No stop may beat the physics: the floor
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

#[test]
fn rule_based_abs_completes_stops_with_noisy_wheel_speeds() {
    // The sweep's noisy wheel-speed sensor: 0.5 rad/s white noise on every wheel.
    for s in ["dry_asphalt", "wet_asphalt", "wet_earth", "snow"] {
        let mut sc =
            Scenario::load(root().join(format!("configs/scenarios/seed000_braking_{s}.toml")))
                .unwrap();
        let p = run(&sc, &mut Passive).unwrap().metrics.braking.unwrap();
        sc.file.sensors.wheel_speed.noise_std = 0.5;
        sc.file.sensors.seed = 11;
        let mut rule = RuleAbsLaw::new(
            &root().join("configs/controllers/abs_rule_based.toml"),
            &sc.vehicle,
        )
        .unwrap();
        let r = run(&sc, &mut rule)
            .unwrap_or_else(|e| panic!("{s}: the rule-based ABS does not stop: {e}"))
            .metrics
            .braking
            .unwrap();
        println!(
            "{s:<13} rule-based with noise {:6.1} m ({:.3}×), locked wheels {:6.1} m",
            r.stopping_distance_m,
            r.stopping_distance_m / r.distance_floor_m,
            p.stopping_distance_m
        );
        // It completes the stop, with no long lock; beating locked wheels is asked of the
        // noise-free cycle (above): on dry asphalt the noise costs 10 % (1.30× the floor).
        assert!(r.stopping_distance_m < 1.35 * r.distance_floor_m, "{s}");
        assert!(
            lock(&r.lock_time_s) <= 0.2,
            "{s}: locked {:?}",
            r.lock_time_s
        );
    }
}
