//! Vehicle files: every file loads into the model its name promises; bad values are rejected
//! with the offending key named.

use plant::models::{AirBrakingCar, SpringKind};
use plant::params::{LoadError, ParamError, VehicleParams, load_vehicle};

fn dir() -> String {
    format!("{}/../configs/vehicles", env!("CARGO_MANIFEST_DIR"))
}

fn text(file: &str) -> String {
    std::fs::read_to_string(format!("{}/{file}", dir())).unwrap()
}

#[test]
fn every_vehicle_file_loads_and_validates() {
    let mut files: Vec<_> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let expected = [
        ("seed000_air_full.toml", "full_air_braking"),
        ("seed001_full.toml", "full_nonlinear"),
        ("seed001_half.toml", "half_nonlinear"),
        ("seed001_quarter.toml", "quarter_nonlinear"),
        ("seed002_quarter.toml", "quarter_linear"),
        ("seed003_hydraulic.toml", "quarter_hydraulic"),
        ("seed004_audi_a8.toml", "quarter_linear"),
    ];
    assert_eq!(files.len(), expected.len(), "{files:?}");
    for (path, (name, model)) in files.iter().zip(expected) {
        assert!(path.ends_with(name), "{path:?}");
        let v = load_vehicle(path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let kind = match v {
            VehicleParams::QuarterLinear(_) => "quarter_linear",
            VehicleParams::QuarterHydraulic(_) => "quarter_hydraulic",
            VehicleParams::QuarterNonlinear(_) => "quarter_nonlinear",
            VehicleParams::HalfNonlinear(_) => "half_nonlinear",
            VehicleParams::FullNonlinear(_) => "full_nonlinear",
            VehicleParams::FullAirBraking(_) => "full_air_braking",
        };
        assert_eq!(kind, model, "{name}");
        println!("{name}: {}", v.name());
    }
}

#[test]
fn out_of_range_values_name_their_key() {
    let cases = [
        (
            "seed004_audi_a8.toml",
            "sprung_mass_kg = 2045.0",
            "sprung_mass_kg = -2045.0",
            ParamError::NotPositive("car.sprung_mass_kg"),
        ),
        (
            "seed001_half.toml",
            "tire_stiffness_n_per_m = 150000.0",
            "tire_stiffness_n_per_m = 0.0",
            ParamError::NotPositive("rear.tire_stiffness_n_per_m"),
        ),
        (
            "seed001_full.toml",
            "damper_extension_ns_per_m = 2178.0",
            "damper_extension_ns_per_m = -1.0",
            ParamError::Negative("front.damper_extension_ns_per_m"),
        ),
        (
            "seed003_hydraulic.toml",
            "supply_pressure_pa = 10342500.0",
            "supply_pressure_pa = nan",
            ParamError::NotPositive("actuator.supply_pressure_pa"),
        ),
        (
            "seed000_air_full.toml",
            "polytropic_index = 1.3",
            "polytropic_index = 1.7",
            ParamError::OutOfRange {
                key: "air.polytropic_index",
                range: "[1, 1.4]",
            },
        ),
        (
            "seed000_air_full.toml",
            "peak_mu = 0.2\nsliding_mu = 0.15",
            "peak_mu = 0.2\nsliding_mu = 0.25",
            ParamError::OutOfRange {
                key: "surfaces.snow.sliding_mu",
                range: "(0, peak_mu]",
            },
        ),
        (
            "seed000_air_full.toml",
            "effective_area_m2 = 0.005",
            "effective_area_m2 = 0.0",
            ParamError::NotPositive("rear.air.effective_area_m2"),
        ),
    ];
    for (file, from, to, want) in cases {
        let t = text(file);
        assert!(t.contains(from), "{file} lacks {from}");
        match VehicleParams::from_toml_str(&t.replacen(from, to, 1)) {
            Err(LoadError::Param(e)) => {
                assert_eq!(e, want);
                println!("{file}: {e}");
            }
            other => panic!("{file}: expected {want:?}, got {other:?}"),
        }
    }
}

#[test]
fn unknown_and_missing_keys_are_named() {
    let t = text("seed001_quarter.toml");
    let err = VehicleParams::from_toml_str(&t.replace("spring_cubic_n_per_m3", "spring_cubic"))
        .unwrap_err()
        .to_string();
    println!("{err}");
    assert!(err.contains("spring_cubic"));
    let err = VehicleParams::from_toml_str(
        &t.replace("model = \"quarter_nonlinear\"", "model = \"quarter\""),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("quarter"), "{err}");
    let err = load_vehicle(format!("{}/no_such_car.toml", dir())).unwrap_err();
    assert!(matches!(err, LoadError::Io { .. }));
}

#[test]
fn model_construction_checks_cross_parameter_limits() {
    let t = text("seed000_air_full.toml");
    // A step too long for the wheel-spin mode at the slip-speed floor.
    let VehicleParams::FullAirBraking(p) = VehicleParams::from_toml_str(
        &t.replace("internal_step_s = 0.001", "internal_step_s = 0.004"),
    )
    .unwrap() else {
        panic!()
    };
    let err = AirBrakingCar::new(&p, SpringKind::Air).unwrap_err();
    assert!(matches!(
        err,
        ParamError::Inconsistent {
            key: "internal_step_s",
            ..
        }
    ));
    println!("{err}");
    // A sliding/peak ratio the Magic Formula's shape factor cannot reach.
    let VehicleParams::FullAirBraking(p) = VehicleParams::from_toml_str(&t.replace(
        "peak_mu = 0.4\nsliding_mu = 0.32",
        "peak_mu = 0.4\nsliding_mu = 0.02",
    ))
    .unwrap() else {
        panic!()
    };
    let err = AirBrakingCar::new(&p, SpringKind::Air).unwrap_err();
    assert_eq!(
        err,
        ParamError::Inconsistent {
            key: "surfaces.wet_earth.sliding_mu",
            reason: "sliding/peak ratio not reachable with a shape factor C in (1, 2)",
        }
    );
    let VehicleParams::FullAirBraking(p) = VehicleParams::from_toml_str(&t).unwrap() else {
        panic!()
    };
    let car = AirBrakingCar::new(&p, SpringKind::Air).unwrap();
    println!(
        "wheel-spin bound {:.0} rad/s, |λ|·h = {:.2}",
        car.wheel_mode_bound_rad_per_s(),
        car.wheel_mode_bound_rad_per_s() * car.internal_step_s()
    );
}
