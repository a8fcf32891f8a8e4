//! `step` allocates nothing: a counting global allocator wraps the system allocator and
//! counts, per thread, every allocation made while a controller steps.
//!
//! The one documented exception is `clarabel`'s `solve` on an MPC tick with an active
//! constraint (see the `mpc` module documentation); that case is measured here and bounded.
#![allow(unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::QuarterCar;
use controllers::Controller;
use controllers::abs::{AbsInput, AbsPid, Levelling, LevellingInput, RuleAbs};
use controllers::bsmc::{BsmcInput, FullBsmc, HalfBsmc, QuarterBsmc};
use controllers::fuzzy::{FuzzySupervisor, FuzzySupervisorConfig, It2Input};
use controllers::lqr::{FullCarLqr, QuarterCarLqr};
use controllers::mpc::{LtiModel, Mpc, MpcConfig, MpcInput, MpcPath};
use controllers::passive::Passive;
use controllers::pid::{Pid, PidConfig, PidInput};
use controllers::skyhook::{CornerVelocities, Skyhook};
use nalgebra::{DMatrix, SVector};

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    // `try_with`: during thread teardown the slot may be gone; those allocations are not ours.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

struct Counting;

// SAFETY: every method forwards to `System` with the caller's arguments unchanged, so the
// `GlobalAlloc` contract is exactly `System`'s; the only addition is a counter increment on
// a const-initialised thread-local `Cell`, which neither allocates nor unwinds.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: `ptr` was allocated by `System` (through this wrapper) with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` (through this wrapper) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.with(Cell::get);
    let r = f();
    let after = ALLOCATIONS.with(Cell::get);
    (r, after - before)
}

#[test]
fn the_counter_sees_allocations() {
    let (v, n) = allocations(|| vec![1u8; 100]);
    assert_eq!(v.len(), 100);
    assert!(n >= 1);
}

#[test]
fn pid_skyhook_passive_steps_do_not_allocate() {
    let pid = Pid::new(common::load_config::<PidConfig>(
        "pid_seed004_root_locus.toml",
    ))
    .unwrap();
    let mut ps = pid.new_state();
    let sky = Skyhook::new(common::load_config("skyhook_semi_active_hybrid.toml")).unwrap();
    let passive = Passive::default();
    let ((), n) = allocations(|| {
        for k in 0..1000 {
            let y = (k as f64 * 0.01).sin();
            std::hint::black_box(pid.step(
                &mut ps,
                &PidInput {
                    setpoint: 0.1,
                    measurement: y,
                },
                0.002,
            ));
            let v = [CornerVelocities {
                body_mps: y,
                wheel_mps: -y,
            }; 4];
            std::hint::black_box(sky.step(&mut (), &v, 0.002));
            std::hint::black_box(passive.step(&mut (), &(), 0.002));
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn fuzzy_abs_levelling_steps_do_not_allocate() {
    let sup = FuzzySupervisor::new(common::load_config::<FuzzySupervisorConfig>(
        "fuzzy_supervisor_seed000.toml",
    ))
    .unwrap();
    let mut abs_cfg: controllers::abs::AbsPidConfig = common::abs_pid_config();
    abs_cfg.fuzzy = true;
    let abs = AbsPid::new(abs_cfg, Some(sup.braking)).unwrap();
    let mut abs_s = abs.new_state();
    let rule = RuleAbs::new(common::rule_abs_config()).unwrap();
    let mut rule_s = rule.new_state();
    let lv = Levelling::new(common::load_config("air_levelling.toml")).unwrap();
    let mut lv_s = lv.new_state();
    let ((), n) = allocations(|| {
        for k in 0..1000 {
            let t = k as f64 * 0.002;
            std::hint::black_box(sup.suspension.evaluate(&It2Input {
                value: 0.05 * (7.0 * t).sin(),
                rate: 0.3 * (7.0 * t).cos(),
            }));
            let inp = AbsInput {
                wheel_speed_radps: [60.0 - 20.0 * (30.0 * t).sin().abs(); 4],
                reference_speed_mps: 20.0,
                driver_demand_kpa: [8000.0; 4],
            };
            std::hint::black_box(abs.step(&mut abs_s, &inp, 0.002));
            std::hint::black_box(rule.step(&mut rule_s, &inp, 0.002));
            std::hint::black_box(lv.step(
                &mut lv_s,
                &LevellingInput {
                    ride_height_m: [0.01 * t; 4],
                    ..LevellingInput::default()
                },
                0.002,
            ));
        }
    });
    assert_eq!(n, 0);
}

fn wang() -> LtiModel {
    LtiModel {
        a: DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
        b: DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        d: None,
    }
}

#[test]
fn mpc_steps_without_an_active_constraint_do_not_allocate() {
    // Unconstrained configuration.
    let mpc = Mpc::new(
        MpcConfig {
            np: 20,
            nc: 4,
            ru: 0.2,
            ..MpcConfig::default()
        },
        &wang(),
        None,
    )
    .unwrap();
    let mut s = mpc.new_state();
    let mut xm = [0.0, 0.0];
    let ((), n) = allocations(|| {
        for _ in 0..200 {
            let out = mpc.step(&mut s, &MpcInput::from_slices(&xm, &[1.0]).unwrap(), 1.0);
            assert_eq!(out.path, MpcPath::Unconstrained);
            let u = out.u[0];
            xm = [xm[0] + xm[1] + 0.5 * u, xm[1] + u];
        }
    });
    assert_eq!(n, 0);

    // Quarter car with force and travel constraints, none active.
    let qc = QuarterCar::load();
    let model = qc.model();
    let cfg: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    let mpc = Mpc::new(cfg, &model, Some(&QuarterCar::travel())).unwrap();
    let mut s = mpc.new_state();
    let inp = MpcInput::from_slices(&[0.01, 0.05, 0.001, -0.02], &[0.0]).unwrap();
    let ((), n) = allocations(|| {
        for _ in 0..200 {
            let out = mpc.step(&mut s, &inp, qc.sample_time_s);
            assert_eq!(out.path, MpcPath::UnconstrainedFeasible);
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn mpc_solver_ticks_allocate_only_inside_clarabel_and_a_bounded_amount() {
    let qc = QuarterCar::load();
    let model = qc.model();
    let cfg: MpcConfig = common::load_config("mpc_seed002_quarter_car.toml");
    let mpc = Mpc::new(cfg, &model, Some(&QuarterCar::travel())).unwrap();
    let mut s = mpc.new_state();
    // Travel near its 8 cm bound and opening at 1 m/s: the travel constraint is active.
    let prev = [0.075, 0.5, 0.0, -0.5];
    let next = &model.a * nalgebra::DVector::from_row_slice(&prev);
    let inp = MpcInput::from_slices(next.as_slice(), &[0.0]).unwrap();
    // Warm-up tick (first solve may size internal buffers).
    mpc.initialize(&mut s, &prev, &[0.0]);
    let out = mpc.step(&mut s, &inp, qc.sample_time_s);
    assert_eq!(out.path, MpcPath::Solver);
    let mut per_tick = Vec::new();
    for _ in 0..50 {
        // Re-initialise so every tick sees the same active constraint.
        mpc.initialize(&mut s, &prev, &[0.0]);
        let (out, n) = allocations(|| mpc.step(&mut s, &inp, qc.sample_time_s));
        assert_eq!(out.path, MpcPath::Solver);
        per_tick.push(n);
    }
    let max = *per_tick.iter().max().unwrap();
    let min = *per_tick.iter().min().unwrap();
    println!("clarabel solve: {min}..={max} allocations per tick");
    // Bounded and not growing with the number of ticks.
    // Measured: one (clarabel's timer map); allow a little slack for other versions.
    assert!(max <= 4, "{per_tick:?}");
    assert_eq!(per_tick[0], *per_tick.last().unwrap());
}

/// The full car with constraint screening and the polish (configs/controllers/mpc_full_car.toml):
/// the reduced QPs are built once per state and updated in place, so a constrained tick
/// allocates only inside clarabel, about once per solve it runs.
#[test]
fn full_car_mpc_ticks_allocate_only_inside_clarabel() {
    let (model, travel) =
        controllers::mpc::full_car_model(&common::seed001_full(), common::LOOP_PERIOD_S, &[])
            .unwrap();
    let cfg: MpcConfig = common::load_config("mpc_full_car.toml");
    assert!(cfg.solver.screening && cfg.solver.polish);
    // The benchmark's tick.
    let prev = common::full_car_hard_state();
    let next = &model.a * nalgebra::DVector::from_row_slice(&prev);
    let inp = MpcInput::from_slices(next.as_slice(), &[0.0; 3]).unwrap();
    // The file's settings (screening and polish) and screening alone: clarabel solves every
    // constrained tick, and allocates inside it.
    let mut alone = cfg.clone();
    alone.solver.polish = false;
    for (what, cfg) in [("screening and polish", cfg), ("screening alone", alone)] {
        let polish = cfg.solver.polish;
        let mpc = Mpc::new(cfg, &model, Some(&travel)).unwrap();
        let mut s = mpc.new_state();
        mpc.initialize(&mut s, &prev, &[0.0; 4]);
        let out = mpc.step(&mut s, &inp, common::LOOP_PERIOD_S);
        assert_eq!(out.path, MpcPath::Solver);
        let mut per_tick = Vec::new();
        for _ in 0..50 {
            mpc.initialize(&mut s, &prev, &[0.0; 4]);
            let (out, n) = allocations(|| mpc.step(&mut s, &inp, common::LOOP_PERIOD_S));
            assert_eq!(out.path, MpcPath::Solver);
            assert_eq!(out.polished, polish);
            assert!(out.solves >= 1, "{out:?}");
            per_tick.push((n, out.solves));
        }
        println!(
            "full car, {what}: (allocations, clarabel solves) per tick {:?}",
            &per_tick[..3]
        );
        // Measured: one allocation (clarabel's timer map) per solve; a little slack for
        // other clarabel versions, and nothing that grows with the ticks.
        for &(n, solves) in &per_tick {
            assert!(n <= 2 * solves as usize + 2, "{per_tick:?}");
        }
        assert_eq!(per_tick[0], *per_tick.last().unwrap());
    }
}

#[test]
fn lqr_and_bsmc_steps_do_not_allocate() {
    let qlqr = QuarterCarLqr::quarter_car(
        common::load_config("lqr_quarter_car.toml"),
        &common::seed003_linear(),
    )
    .unwrap();
    let full = common::seed001_full();
    let flqr = FullCarLqr::full_car(common::load_config("lqr_full_car.toml"), &full).unwrap();
    let qb = QuarterBsmc::quarter(
        common::load_config("bsmc_seed001_quarter.toml"),
        &common::seed001_quarter(),
    )
    .unwrap();
    let hb = HalfBsmc::half(
        common::load_config("bsmc_seed001_half.toml"),
        &common::seed001_half(),
    )
    .unwrap();
    let fb = FullBsmc::full(common::load_config("bsmc_seed001_full.toml"), &full).unwrap();
    assert!(fb.config().tire_load_feedback.is_some());
    let (mut qs, mut hs, mut fs) = (qb.new_state(), hb.new_state(), fb.new_state());
    let ((), n) = allocations(|| {
        // Includes the first ticks, which plan the reference.
        for k in 0..1000 {
            let t = k as f64 * 0.002;
            let w = (9.0 * t).sin();
            let x4 = SVector::<f64, 4>::new(0.01 * w, 0.2 * w, 0.002 * w, -0.3 * w);
            std::hint::black_box(qlqr.step(&mut (), &x4, 0.002));
            let x14 = SVector::<f64, 14>::from_fn(|i, _| 0.01 * w * (i as f64 - 7.0));
            std::hint::black_box(flqr.step(&mut (), &x14, 0.002));
            let q = BsmcInput {
                position: [0.02 * w],
                rate: [0.1 * w],
                deflection_m: [0.03 * w],
                deflection_rate_mps: [-0.2 * w],
                dynamic_tire_load_n: [500.0 * w],
                tire_load_fresh: None,
            };
            std::hint::black_box(qb.step(&mut qs, &q, 0.002));
            let h = BsmcInput {
                position: [0.02 * w, 0.01 * w],
                rate: [0.1 * w, -0.05 * w],
                deflection_m: [0.03 * w, -0.02 * w],
                deflection_rate_mps: [-0.2 * w, 0.1 * w],
                dynamic_tire_load_n: [500.0 * w, -300.0 * w],
                tire_load_fresh: None,
            };
            std::hint::black_box(hb.step(&mut hs, &h, 0.002));
            let f = BsmcInput {
                position: [0.02 * w, 0.01 * w, -0.005 * w],
                rate: [0.1 * w, -0.05 * w, 0.02 * w],
                deflection_m: [0.03 * w, -0.02 * w, 0.01 * w, 0.0],
                deflection_rate_mps: [-0.2 * w, 0.1 * w, 0.3 * w, -0.1 * w],
                dynamic_tire_load_n: [500.0 * w, -300.0 * w, 200.0 * w, 0.0],
                tire_load_fresh: None,
            };
            std::hint::black_box(fb.step(&mut fs, &f, 0.002));
        }
    });
    assert_eq!(n, 0);
}
