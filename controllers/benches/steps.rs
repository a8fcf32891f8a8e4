//! One `step` of each controller. Goals: PID and skyhook ≤ 100 ns, IT2 supervisor ≤ 5 µs,
//! MPC quarter car (4 states, 1 input, Np 10, Nc 5, force and travel constraints) ≤ 50 µs,
//! MPC full car (14 states, 4 forces, Np 10, Nc 5, force and travel constraints per corner)
//! ≤ 300 µs,
//! LQR full car (14 states, 4 forces) ≤ 1 µs, BSMC full car (3 laws, 4 forces) ≤ 2 µs.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use common::QuarterCar;
use controllers::Controller;
use controllers::abs::{AbsInput, AbsPid, AbsPidConfig, Levelling, LevellingInput, RuleAbs};
use controllers::bsmc::{BsmcInput, FullBsmc, QuarterBsmc};
use controllers::fuzzy::{FuzzySupervisor, FuzzySupervisorConfig, It2Input, TypeReduction};
use controllers::lqr::{FullCarLqr, QuarterCarLqr};
use controllers::mpc::{Mpc, MpcConfig, MpcInput, MpcPath, full_car_model};
use controllers::pid::{Pid, PidConfig, PidInput};
use controllers::skyhook::{CornerVelocities, Skyhook, SkyhookLaw};
use criterion::{Criterion, criterion_group, criterion_main};

fn pid(c: &mut Criterion) {
    let pid = Pid::new(common::load_config::<PidConfig>(
        "pid_seed004_root_locus.toml",
    ))
    .unwrap();
    let mut s = pid.new_state();
    let mut y = 0.0;
    c.bench_function("pid_step", |b| {
        b.iter(|| {
            y += 1e-6;
            let inp = PidInput {
                setpoint: 0.01,
                measurement: black_box(y),
            };
            black_box(pid.step(&mut s, &inp, black_box(0.002)))
        });
    });
}

fn skyhook(c: &mut Criterion) {
    let sh: controllers::skyhook::SkyhookConfig =
        common::load_config("skyhook_semi_active_hybrid.toml");
    let corner = SkyhookLaw::new(sh.front).unwrap();
    let car = Skyhook::new(sh).unwrap();
    let v = CornerVelocities {
        body_mps: 0.2,
        wheel_mps: -0.1,
    };
    c.bench_function("skyhook_corner_step", |b| {
        b.iter(|| black_box(corner.step(&mut (), black_box(&v), 0.002)));
    });
    let v4 = [v, v, v, v];
    c.bench_function("skyhook_full_car_step", |b| {
        b.iter(|| black_box(car.step(&mut (), black_box(&v4), 0.002)));
    });
}

fn fuzzy(c: &mut Criterion) {
    let mut cfg: FuzzySupervisorConfig = common::load_config("fuzzy_supervisor_seed000.toml");
    let sup = FuzzySupervisor::new(cfg).unwrap();
    cfg.suspension.type_reduction = TypeReduction::Km;
    let sup_km = FuzzySupervisor::new(cfg).unwrap();
    let inp = It2Input {
        value: 0.037,
        rate: -0.41,
    };
    c.bench_function("it2_supervisor_step_ekm", |b| {
        b.iter(|| black_box(sup.suspension.step(&mut (), black_box(&inp), 0.002)));
    });
    c.bench_function("it2_supervisor_step_km", |b| {
        b.iter(|| black_box(sup_km.suspension.step(&mut (), black_box(&inp), 0.002)));
    });
}

fn mpc(c: &mut Criterion) {
    let qc = QuarterCar::load();
    let model = qc.model();
    let cfg: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    let mpc = Mpc::new(cfg, &model, Some(&QuarterCar::travel())).unwrap();
    let mut s = mpc.new_state();

    let quiet = [0.01, 0.05, 0.001, -0.02];
    let inp = MpcInput::from_slices(&quiet, &[0.0]).unwrap();
    assert_eq!(
        mpc.step(&mut s, &inp, qc.sample_time_s).path,
        MpcPath::UnconstrainedFeasible
    );
    c.bench_function("mpc_quarter_car_step_constraints_inactive", |b| {
        b.iter(|| {
            mpc.initialize(&mut s, &quiet, &[0.0]);
            black_box(mpc.step(&mut s, black_box(&inp), qc.sample_time_s))
        });
    });

    // Travel near its bound and opening fast: the travel (and force) constraints are active.
    let hard = [0.075, 0.5, 0.0, -0.5];
    let next = &model.a * nalgebra::DVector::from_row_slice(&hard);
    let inp = MpcInput::from_slices(next.as_slice(), &[0.0]).unwrap();
    mpc.initialize(&mut s, &hard, &[0.0]);
    assert_eq!(
        mpc.step(&mut s, &inp, qc.sample_time_s).path,
        MpcPath::Solver
    );
    c.bench_function("mpc_quarter_car_step_constraints_active", |b| {
        b.iter(|| {
            mpc.initialize(&mut s, &hard, &[0.0]);
            black_box(mpc.step(&mut s, black_box(&inp), qc.sample_time_s))
        });
    });

    // The same tick with clarabel's default accuracy settings, for comparison.
    let cfg = MpcConfig {
        solver: controllers::mpc::MpcSolverConfig::default(),
        ..common::load_config("mpc_seed002_quarter_car.toml")
    };
    let mpc = Mpc::new(cfg, &model, Some(&QuarterCar::travel())).unwrap();
    let mut s = mpc.new_state();
    c.bench_function(
        "mpc_quarter_car_step_constraints_active_default_solver",
        |b| {
            b.iter(|| {
                mpc.initialize(&mut s, &hard, &[0.0]);
                black_box(mpc.step(&mut s, black_box(&inp), qc.sample_time_s))
            });
        },
    );
}

fn mpc_full_car(c: &mut Criterion) {
    let (model, travel) =
        full_car_model(&common::seed001_full(), common::LOOP_PERIOD_S, &[]).unwrap();
    let cfg: MpcConfig = common::load_config("mpc_full_car.toml");
    // Constraints active, so the QP is solved.
    let hard = common::full_car_hard_state();
    let next = &model.a * nalgebra::DVector::from_row_slice(&hard);
    let inp = MpcInput::from_slices(next.as_slice(), &[0.0; 3]).unwrap();
    // Baseline: the same tick with screening alone (clarabel on the screened rows, no polish).
    let mut alone = cfg.clone();
    alone.solver.polish = false;
    let clarabel = Mpc::new(alone, &model, Some(&travel)).unwrap();
    let mut sc = clarabel.new_state();
    clarabel.initialize(&mut sc, &hard, &[0.0; 4]);
    let out = clarabel.step(&mut sc, &inp, common::LOOP_PERIOD_S);
    assert!(out.path == MpcPath::Solver && out.solves >= 1);
    c.bench_function(
        "baseline: mpc full car, screening alone (clarabel, warm)",
        |b| {
            b.iter(|| {
                clarabel.initialize(&mut sc, &hard, &[0.0; 4]);
                black_box(clarabel.step(&mut sc, black_box(&inp), common::LOOP_PERIOD_S))
            });
        },
    );
    let mpc = Mpc::new(cfg, &model, Some(&travel)).unwrap();
    let mut s = mpc.new_state();
    mpc.initialize(&mut s, &hard, &[0.0; 4]);
    assert_eq!(
        mpc.step(&mut s, &inp, common::LOOP_PERIOD_S).path,
        MpcPath::Solver
    );
    // With screening and polish (mpc_full_car.toml). Cold: `reset` forgets the previous
    // tick's active set, so the screening guess starts from nothing (one clarabel solve of 6
    // of the 120 rows on this tick).
    c.bench_function("mpc_full_car_step_constraints_active", |b| {
        b.iter(|| {
            mpc.reset(&mut s);
            mpc.initialize(&mut s, &hard, &[0.0; 4]);
            black_box(mpc.step(&mut s, black_box(&inp), common::LOOP_PERIOD_S))
        });
    });
    // Warm: the previous tick's active set (here the same tick's) starts the guess, as in a
    // running loop (one solve of the same rows; a shorter polish).
    c.bench_function("mpc_full_car_step_constraints_active_warm", |b| {
        b.iter(|| {
            mpc.initialize(&mut s, &hard, &[0.0; 4]);
            black_box(mpc.step(&mut s, black_box(&inp), common::LOOP_PERIOD_S))
        });
    });
}

fn abs(c: &mut Criterion) {
    let sup = FuzzySupervisor::new(common::load_config::<FuzzySupervisorConfig>(
        "fuzzy_supervisor_seed000.toml",
    ))
    .unwrap();
    let mut cfg: AbsPidConfig = common::abs_pid_config();
    let plain = AbsPid::new(cfg, None).unwrap();
    cfg.fuzzy = true;
    let shaped = AbsPid::new(cfg, Some(sup.braking)).unwrap();
    let rule = RuleAbs::new(common::rule_abs_config()).unwrap();
    let lv = Levelling::new(common::load_config("air_levelling.toml")).unwrap();
    let inp = AbsInput {
        wheel_speed_radps: [52.0, 50.0, 55.0, 54.0],
        reference_speed_mps: 20.0,
        driver_demand_kpa: [8000.0; 4],
    };
    let mut s = plain.new_state();
    c.bench_function("abs_pid_step_4_wheels", |b| {
        b.iter(|| black_box(plain.step(&mut s, black_box(&inp), 0.002)));
    });
    let mut s = shaped.new_state();
    c.bench_function("abs_pid_fuzzy_step_4_wheels", |b| {
        b.iter(|| black_box(shaped.step(&mut s, black_box(&inp), 0.002)));
    });
    let mut s = rule.new_state();
    c.bench_function("abs_rule_based_step_4_wheels", |b| {
        b.iter(|| black_box(rule.step(&mut s, black_box(&inp), 0.002)));
    });
    let mut s = lv.new_state();
    let h = LevellingInput {
        ride_height_m: [0.004, -0.002, 0.011, 0.0],
        ..LevellingInput::default()
    };
    c.bench_function("levelling_step_4_corners", |b| {
        b.iter(|| black_box(lv.step(&mut s, black_box(&h), 0.002)));
    });
}

fn lqr(c: &mut Criterion) {
    let q = QuarterCarLqr::quarter_car(
        common::load_config("lqr_quarter_car.toml"),
        &common::seed003_linear(),
    )
    .unwrap();
    let x4 = nalgebra::SVector::<f64, 4>::new(0.01, 0.2, 0.002, -0.3);
    c.bench_function("lqr_quarter_car_step", |b| {
        b.iter(|| black_box(q.step(&mut (), black_box(&x4), 0.002)));
    });
    let f = FullCarLqr::full_car(
        common::load_config("lqr_full_car.toml"),
        &common::seed001_full(),
    )
    .unwrap();
    let x14 = nalgebra::SVector::<f64, 14>::from_fn(|i, _| 1e-3 * (i as f64 - 6.5));
    c.bench_function("lqr_full_car_step", |b| {
        b.iter(|| black_box(f.step(&mut (), black_box(&x14), 0.002)));
    });
}

fn bsmc(c: &mut Criterion) {
    let q = QuarterBsmc::quarter(
        common::load_config("bsmc_seed001_quarter.toml"),
        &common::seed001_quarter(),
    )
    .unwrap();
    let mut qs = q.new_state();
    let qi = BsmcInput {
        position: [0.02],
        rate: [0.1],
        deflection_m: [0.03],
        deflection_rate_mps: [-0.2],
        dynamic_tire_load_n: [500.0],
        tire_load_fresh: None,
    };
    c.bench_function("bsmc_quarter_car_step", |b| {
        b.iter(|| black_box(q.step(&mut qs, black_box(&qi), 0.002)));
    });
    // Full car with its configuration's tire-load feedback.
    let f = FullBsmc::full(
        common::load_config("bsmc_seed001_full.toml"),
        &common::seed001_full(),
    )
    .unwrap();
    let mut fs = f.new_state();
    let fi = BsmcInput {
        position: [0.02, 0.01, -0.005],
        rate: [0.1, -0.05, 0.02],
        deflection_m: [0.03, -0.02, 0.01, 0.0],
        deflection_rate_mps: [-0.2, 0.1, 0.3, -0.1],
        dynamic_tire_load_n: [500.0, -300.0, 200.0, 0.0],
        tire_load_fresh: None,
    };
    c.bench_function("bsmc_full_car_step", |b| {
        b.iter(|| black_box(f.step(&mut fs, black_box(&fi), 0.002)));
    });
}

criterion_group!(
    benches,
    pid,
    skyhook,
    fuzzy,
    mpc,
    mpc_full_car,
    abs,
    lqr,
    bsmc
);
criterion_main!(benches);
