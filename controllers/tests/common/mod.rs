//! Helpers shared by the integration tests and the benchmarks: configuration loaders, the
//! plant's vehicles and roads, and a closed-loop simulation of a controller on a plant model.
#![allow(dead_code)]

use std::path::PathBuf;

use controllers::mpc::{LinearOutput, LtiModel, discretize_zoh};
use nalgebra::DMatrix;
use plant::integrate::Stepper;
use plant::models::{Input, Model, Outputs};
use plant::params::{
    FullCarParams, HalfCarParams, QuarterHydraulicParams, QuarterLinearParams,
    QuarterNonlinearParams, VehicleParams, load_vehicle,
};
use plant::road::{Road, RoadConfig};
use serde::de::DeserializeOwned;

/// Controller period of the closed-loop tests and of the discrete models (500 Hz).
pub const LOOP_PERIOD_S: f64 = 0.002;

/// The full-car MPC's benchmark tick (seed 001's full car state): the front-left wheel 0.13 m
/// below the body and closing fast, the body heaving up, so the travel and force constraints
/// are active.
pub fn full_car_hard_state() -> [f64; 14] {
    let mut x = [0.0; 14];
    x[plant::models::full::ZU[0]] = -0.13;
    x[plant::models::full::VZG] = 0.3;
    x[plant::models::full::VZU[0]] = -0.8;
    x
}

fn repo_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The folder with the controllers' TOML files.
pub fn configs_dir() -> PathBuf {
    repo_dir().join("configs/controllers")
}

/// Parses `configs/controllers/<name>`.
pub fn load_config<T: DeserializeOwned>(name: &str) -> T {
    let path = configs_dir().join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    toml::from_str(&text).unwrap_or_else(|e| panic!("cannot parse {}: {e}", path.display()))
}

/// Loads and validates `configs/vehicles/<name>`.
pub fn vehicle(name: &str) -> VehicleParams {
    let path = repo_dir().join("configs/vehicles").join(name);
    load_vehicle(&path).unwrap_or_else(|e| panic!("cannot load {}: {e}", path.display()))
}

/// Seed 001's nonlinear quarter car.
pub fn seed001_quarter() -> QuarterNonlinearParams {
    match vehicle("seed001_quarter.toml") {
        VehicleParams::QuarterNonlinear(p) => p,
        other => panic!("unexpected model {}", other.name()),
    }
}

/// Seed 001's nonlinear half car.
pub fn seed001_half() -> HalfCarParams {
    match vehicle("seed001_half.toml") {
        VehicleParams::HalfNonlinear(p) => p,
        other => panic!("unexpected model {}", other.name()),
    }
}

/// Seed 001's nonlinear full car.
pub fn seed001_full() -> FullCarParams {
    match vehicle("seed001_full.toml") {
        VehicleParams::FullNonlinear(p) => p,
        other => panic!("unexpected model {}", other.name()),
    }
}

/// Seed 003's hydraulic quarter car.
pub fn seed003_hydraulic() -> QuarterHydraulicParams {
    match vehicle("seed003_hydraulic.toml") {
        VehicleParams::QuarterHydraulic(p) => p,
        other => panic!("unexpected model {}", other.name()),
    }
}

/// Seed 003's car (the Lin & Kanellakopoulos benchmark) as a linear quarter car: the passive
/// suspension of `seed003_hydraulic.toml` without its actuator model (an ideal force input).
pub fn seed003_linear() -> plant::models::QuarterCar {
    let h = seed003_hydraulic();
    let p = QuarterLinearParams {
        name: h.name,
        gravity_mps2: h.gravity_mps2,
        car: h.car,
    };
    plant::models::QuarterCar::new(&p).expect("seed 003 car")
}

/// Parses `configs/roads/<name>` and builds it for a vehicle of the given wheelbase.
pub fn road(name: &str, wheelbase_m: f64) -> Road {
    let path = repo_dir().join("configs/roads").join(name);
    let cfg = RoadConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Road::new(&cfg, wheelbase_m, 1).expect("road")
}

/// The linear quarter car the MPC tests and benchmarks use: seed 003's car in seed 002's
/// layout (`QuarterCar::state_space_seed002`), actuator-force input only (the road velocity is
/// a disturbance to the MPC), sampled at [`LOOP_PERIOD_S`].
#[derive(Debug, Clone, Copy)]
pub struct QuarterCar {
    pub car: plant::models::QuarterCar,
    pub sample_time_s: f64,
}

impl QuarterCar {
    pub fn load() -> Self {
        Self {
            car: seed003_linear(),
            sample_time_s: LOOP_PERIOD_S,
        }
    }

    /// Continuous model, state `[zs − zu, żs, zu − zr, żu]`, input the actuator force.
    pub fn continuous(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let ss = self.car.state_space_seed002();
        let a = DMatrix::from_fn(4, 4, |i, j| ss.a[(i, j)]);
        let b = DMatrix::from_fn(4, 1, |i, _| ss.b[(i, 1)]);
        (a, b)
    }

    /// Discrete model; output body acceleration (with feedthrough from the force).
    pub fn model(&self) -> LtiModel {
        let ss = self.car.state_space_seed002();
        let (a, b) = self.continuous();
        let (ad, bd) = discretize_zoh(&a, &b, self.sample_time_s).expect("discretisation");
        LtiModel {
            a: ad,
            b: bd,
            c: DMatrix::from_fn(1, 4, |_, j| ss.c[(0, j)]),
            d: Some(DMatrix::from_element(1, 1, ss.d[(0, 1)])),
        }
    }

    /// Suspension travel `zs − zu`, the first state.
    pub fn travel() -> LinearOutput {
        LinearOutput {
            c: DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]),
            d: None,
        }
    }
}

/// A closed-loop record: one entry per controller tick.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Tick times, s.
    pub t: Vec<f64>,
    /// The plant's outputs at each tick, with that tick's command applied.
    pub outputs: Vec<Outputs>,
}

impl Trace {
    /// Largest |f(outputs)| over the record.
    pub fn peak(&self, f: impl Fn(&Outputs) -> f64) -> f64 {
        self.outputs.iter().fold(0.0, |m, o| m.max(f(o).abs()))
    }

    /// Largest |f(outputs)| from time `t0` on.
    pub fn peak_after(&self, t0: f64, f: impl Fn(&Outputs) -> f64) -> f64 {
        self.t
            .iter()
            .zip(&self.outputs)
            .filter(|(t, _)| **t >= t0)
            .fold(0.0, |m, (_, o)| m.max(f(o).abs()))
    }
}

/// Runs `model` on `road` for `t_end` seconds. Every `loop_period_s` the controller sees the
/// plant's outputs (with the previous command applied) and writes its command into the
/// plant input (`force_n` or `spool_cmd_m`), which is then held for the period; the plant is
/// integrated by RK4 in steps of at most `internal_step_s`, the road evaluated at every stage.
/// Recording starts at `record_from_s`.
#[allow(clippy::too_many_arguments)]
pub fn simulate<M: Model<N> + Clone, const N: usize>(
    model: &M,
    road: &Road,
    internal_step_s: f64,
    loop_period_s: f64,
    t_end: f64,
    record_from_s: f64,
    mut controller: impl FnMut(&Outputs, &mut Input),
) -> Trace {
    let mut sim = Stepper::new(model.clone(), model.rest_state(), internal_step_s);
    let mut input = Input::default();
    let set_road = |t: f64, u: &mut Input| {
        for (i, r) in road.all(t).iter().enumerate() {
            u.road_m[i] = r.z_m;
            u.road_rate_mps[i] = r.zdot_mps;
        }
    };
    let ticks = (t_end / loop_period_s).round() as usize;
    let mut trace = Trace::default();
    for k in 0..ticks {
        let t = k as f64 * loop_period_s;
        set_road(t, &mut input);
        let measured = model.outputs(t, sim.state(), &input);
        controller(&measured, &mut input);
        if t >= record_from_s - 1e-12 {
            trace.t.push(t);
            trace.outputs.push(model.outputs(t, sim.state(), &input));
        }
        sim.advance_with(&input, loop_period_s, set_road);
    }
    trace
}

/// Rolling radius of seed 000's braking car (`configs/vehicles/seed000_air_full.toml`).
pub fn seed000_wheel_radius() -> f64 {
    match vehicle("seed000_air_full.toml") {
        VehicleParams::FullAirBraking(p) => p.wheel.radius_m,
        _ => panic!("seed000_air_full.toml is not a braking car"),
    }
}

/// `configs/controllers/abs_pid_seed000.toml` with the vehicle's wheel radius.
pub fn abs_pid_config() -> controllers::abs::AbsPidConfig {
    let mut c: controllers::abs::AbsPidConfig = load_config("abs_pid_seed000.toml");
    c.wheel_radius_m = seed000_wheel_radius();
    c
}

/// `configs/controllers/abs_rule_based.toml` with the vehicle's wheel radius.
pub fn rule_abs_config() -> controllers::abs::RuleAbsConfig {
    let mut c: controllers::abs::RuleAbsConfig = load_config("abs_rule_based.toml");
    c.wheel_radius_m = seed000_wheel_radius();
    c
}
