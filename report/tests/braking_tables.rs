//! Seed 000's braking tables (`report::braking`): the structs `chassis-report seeds` renders,
//! checked against physics computed independently here.

use std::path::Path;
use std::sync::OnceLock;

use plant::metrics::stopping_distance_floor_m;
use plant::models::{AirBrakingCar, SpringKind};
use plant::params::VehicleParams;
use plant::scenario::Scenario;
use report::braking::{
    BrakeKind, Files, MAX_FLOOR_RATIO, MAX_LOCK_S, SURFACES, Seed000, Selection, SuspensionKind,
    TABLE5, floors, seed000_selected,
};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The tables as `chassis-report seeds` computes them: every row in an optimised build; in a
/// debug build (minutes for the NN-predictive rows) Table 4 and the passive rows.
fn tables() -> &'static Seed000 {
    static T: OnceLock<Seed000> = OnceLock::new();
    let selection = if cfg!(debug_assertions) {
        Selection::Passive
    } else {
        Selection::All
    };
    T.get_or_init(|| {
        seed000_selected(&Files::new(root()), selection)
            .expect("seed 000 tables")
            .0
    })
}

/// Shortest stop with rolling resistance and drag, integrated in speed with Simpson's rule.
fn integrated_floor(sc: &Scenario) -> (f64, f64) {
    let VehicleParams::FullAirBraking(p) = &sc.vehicle else {
        panic!("a braking car")
    };
    let car = AirBrakingCar::new(p, SpringKind::Air).unwrap();
    let mu = sc.peak_mu().unwrap();
    let r = &p.resistance;
    let k = 0.5 * r.air_density_kg_per_m3 * r.drag_coefficient * car.frontal_area_m2()
        / car.total_mass_kg();
    let decel = |v: f64| {
        let kmh = v * 3.6;
        (mu + r.rolling_base + r.rolling_per_kmh2 * kmh * kmh) * p.gravity_mps2 + k * v * v
    };
    let v0 = sc.file.braking.unwrap().initial_speed_mps;
    let n = 20_000;
    let h = v0 / f64::from(n);
    let (mut x, mut t) = (0.0, 0.0);
    for i in 0..n {
        let v = f64::from(i) * h;
        let simpson = |f: &dyn Fn(f64) -> f64| h / 6.0 * (f(v) + 4.0 * f(v + 0.5 * h) + f(v + h));
        x += simpson(&|v| v / decel(v));
        t += simpson(&|v| 1.0 / decel(v));
    }
    (x, t)
}

#[test]
fn floors_agree_with_an_independent_integration() {
    for s in SURFACES {
        let sc = Scenario::load(Files::new(root()).scenario(s)).unwrap();
        let f = floors(&sc).unwrap();
        let (x, t) = integrated_floor(&sc);
        assert!(
            (f.strict_m - x).abs() < 1e-6 * x,
            "{s:?}: {} vs {x}",
            f.strict_m
        );
        assert!(
            (f.strict_time_s - t).abs() < 1e-6 * t,
            "{s:?}: {} vs {t}",
            f.strict_time_s
        );
        let g = f.gravity_mps2;
        let v0 = f.initial_speed_mps;
        assert_eq!(f.peak_m, stopping_distance_floor_m(v0, f.peak_mu, g));
        assert_eq!(f.sliding_m, stopping_distance_floor_m(v0, f.sliding_mu, g));
        assert!(f.strict_m < f.peak_m && f.peak_m < f.sliding_m);
    }
    // The seed 000 digest's physics check: 26.4 m at μ 0.9 and 118.8 m at μ 0.2 from 21.6 m/s.
    assert!((stopping_distance_floor_m(21.6, 0.9, 9.81) - 26.4).abs() < 0.05);
    assert!((stopping_distance_floor_m(21.6, 0.2, 9.81) - 118.9).abs() < 0.05);
}

#[test]
fn every_abs_stop_meets_the_requirement_and_the_physics() {
    let t = tables();
    let mut count = 0;
    for (c, s, stop) in t.abs_stops() {
        let f = t.floors.iter().find(|(x, _)| *x == s).unwrap().1;
        println!(
            "{:<52} {:<12} {:6.2} m {:5.2} s {:.3}× lock {:.3} s",
            c.label,
            format!("{s:?}"),
            stop.distance_m,
            stop.time_s,
            stop.floor_ratio,
            stop.max_lock_s
        );
        assert!(stop.distance_m >= f.strict_m, "{}: below physics", c.label);
        assert!(
            stop.time_s >= f.strict_time_s,
            "{}: faster than physics",
            c.label
        );
        assert!(
            stop.floor_ratio <= MAX_FLOOR_RATIO,
            "{} on {s:?}: {:.3}× the floor",
            c.label,
            stop.floor_ratio
        );
        assert!(
            stop.max_lock_s <= MAX_LOCK_S,
            "{} on {s:?}: a wheel locked for {} s",
            c.label,
            stop.max_lock_s
        );
        assert!((stop.floor_ratio * f.peak_m - stop.distance_m).abs() < 1e-9);
        count += 1;
    }
    // At least the passive rows on every surface; every row that ran in an optimised build.
    assert!(count >= 8, "{count} ABS stops ran");
    if !cfg!(debug_assertions) {
        for r in &t.table5 {
            for c in &r.cells {
                if let report::braking::Outcome::NotAvailable(why) = &c.ours {
                    println!("{}: not available: {why}", r.configuration.label);
                }
            }
        }
    }
}

#[test]
fn without_abs_the_wheels_lock_and_the_stop_is_longer() {
    let t = tables();
    assert_eq!(t.table4.configuration.brakes, BrakeKind::Driver);
    for (k, c) in t.table4.cells.iter().enumerate() {
        let f = t.floors[k].1;
        let stop = c.ours.stop().expect("Table 4 always runs");
        // Locked wheels: sliding friction (less rolling resistance and drag help).
        assert!(
            stop.max_lock_s > 0.5 * stop.time_s,
            "{:?} did not lock",
            c.surface
        );
        assert!(stop.distance_m >= f.strict_m && stop.distance_m <= 1.1 * f.sliding_m);
        for r in &t.table5 {
            if let Some(abs) = r.cells[k].ours.stop() {
                assert!(
                    abs.distance_m < stop.distance_m,
                    "{} {:?}",
                    r.configuration.label,
                    c.surface
                );
            }
        }
    }
}

#[test]
fn seed_figures_below_the_floor_are_flagged() {
    let t = tables();
    let rows: Vec<_> = std::iter::once(&t.table4).chain(t.table5.iter()).collect();
    let mut flagged = 0;
    for r in &rows {
        for (k, c) in r.cells.iter().enumerate() {
            let f = t.floors[k].1;
            assert_eq!(c.seed_distance_impossible, c.seed.distance_m < f.strict_m);
            assert_eq!(c.seed_time_impossible, c.seed.time_s < f.strict_time_s);
            flagged += usize::from(c.seed_distance_impossible);
        }
    }
    // The seed's best dry figure (25 m; the floor at μ 0.85 is 28 m) and every snow figure
    // (84–101.5 m against 118.9 m) are impossible.
    let best = t
        .table5
        .iter()
        .find(|r| r.configuration.key == "tuned_integrated_abs")
        .unwrap();
    assert_eq!(best.cells[0].seed.distance_m, 25.0);
    assert!(best.cells[0].seed_distance_impossible && best.cells[0].seed_time_impossible);
    assert!(rows.iter().all(|r| r.cells[3].seed_distance_impossible));
    assert!(flagged >= 8, "{flagged}");
    assert!(t.notes.iter().any(|n| n.contains("marked ✗")));
}

#[test]
fn the_six_configurations_are_the_seeds() {
    let t = tables();
    assert_eq!(t.table5.len(), 6);
    for (r, c) in t.table5.iter().zip(TABLE5) {
        assert_eq!(r.configuration, c);
        assert_eq!(r.cells.len(), 4);
    }
    let kinds: Vec<_> = TABLE5.iter().map(|c| (c.suspension, c.brakes)).collect();
    for s in [
        SuspensionKind::Passive,
        SuspensionKind::NnFixedTrack,
        SuspensionKind::NnFuzzyTrack,
    ] {
        for b in [BrakeKind::Abs, BrakeKind::IntegratedAbs] {
            assert_eq!(kinds.iter().filter(|k| **k == (s, b)).count(), 1);
        }
    }
    // Published figures as in the file (spot checks against the seed's Table 5).
    assert_eq!(t.table5[0].cells[0].seed.distance_m, 60.7);
    assert_eq!(t.table5[5].cells[3].seed.time_s, 8.21);
    assert_eq!(t.table4.cells[2].seed.distance_m, 89.0);
}

/// The ABS with the pedal applied at once: within the 1.05 goal on every surface (the gap to
/// it in Table 5 is the driver's pedal ramp, which an ABS cannot shorten), no wheel locked,
/// and never longer than with the ramp by more than the run-to-run detail of the stop.
#[test]
fn abs_with_an_instant_pedal_meets_the_goal() {
    let t = tables();
    assert!(t.pedal_ramp_s > 0.0);
    assert_eq!(t.instant_pedal.len(), SURFACES.len());
    for (surface, o) in &t.instant_pedal {
        let stop = o.stop().expect("the passive ABS runs in every build");
        println!(
            "{surface:?}: instant pedal {:.3}× the floor",
            stop.floor_ratio
        );
        assert!(
            stop.floor_ratio <= 1.05,
            "{surface:?}: {}",
            stop.floor_ratio
        );
        assert!(
            stop.max_lock_s <= MAX_LOCK_S,
            "{surface:?}: lock {}",
            stop.max_lock_s
        );
        let ramped = t
            .abs_stops()
            .find(|(c, s, _)| c.key == TABLE5[0].key && s == surface)
            .map(|(_, _, st)| st.floor_ratio)
            .unwrap();
        assert!(
            stop.floor_ratio <= ramped + 0.005,
            "{surface:?}: {} vs {ramped}",
            stop.floor_ratio
        );
    }
}
