//! ABS (slip, PID slip control, rule-based cycle) and air-spring levelling.

mod common;

use approx::assert_abs_diff_eq;
use controllers::Controller;
use controllers::abs::{
    AbsConfigError, AbsInput, AbsPhase, AbsPid, AbsPidConfig, Levelling, LevellingConfig,
    LevellingInput, RuleAbs, RuleAbsConfig, SlipError, slip,
};
use controllers::fuzzy::{FuzzySupervisor, FuzzySupervisorConfig};
use proptest::prelude::*;

#[test]
fn slip_formula() {
    // S = 1 − ω·Rw/Ux
    assert_abs_diff_eq!(
        slip(60.0, 0.3, 20.0, 2.0),
        1.0 - 18.0 / 20.0,
        epsilon = 1e-15
    );
    assert_eq!(slip(0.0, 0.3, 20.0, 2.0), 1.0);
    assert_abs_diff_eq!(slip(20.0 / 0.3, 0.3, 20.0, 2.0), 0.0, epsilon = 1e-15);
    // Driven wheel: negative slip.
    assert!(slip(80.0, 0.3, 20.0, 2.0) < 0.0);
    // Low speed: denominator held at the minimum speed; at standstill 0.
    assert_abs_diff_eq!(slip(0.0, 0.3, 1.0, 2.0), 0.5, epsilon = 1e-15);
    assert_eq!(slip(0.0, 0.3, 0.0, 2.0), 0.0);
    assert_eq!(slip(f64::NAN, 0.3, 20.0, 2.0), 0.0);
    assert_eq!(slip(-1000.0, 0.3, 20.0, 2.0), 1.0);
}

fn abs_input(slips: [f64; 4], ux: f64, demand: f64) -> AbsInput {
    AbsInput {
        wheel_speed_radps: slips.map(|s| (1.0 - s) * ux / 0.3),
        reference_speed_mps: ux,
        driver_demand_kpa: [demand; 4],
    }
}

/// The seed's plain form of the tuned configuration: slip error, fixed target 0.2, gains in
/// kPa per unit slip.
fn seed_form() -> AbsPidConfig {
    let mut cfg: AbsPidConfig = common::abs_pid_config();
    cfg.error = SlipError::Slip;
    cfg.slip_schedule = None;
    cfg.slip_target_min = 0.1;
    cfg.slip_target_max = 0.3;
    cfg.pid.kp = 20000.0;
    cfg.pid.ki = 200000.0;
    cfg
}

#[test]
fn pid_slip_control_hand_case() {
    let cfg = seed_form();
    assert_eq!(cfg.slip_target, 0.2);
    let abs = AbsPid::new(cfg, None).unwrap();
    let mut s = abs.new_state();
    let dt = 0.002;
    // Slip 0.3 > target from the first tick, demand 5000 kPa. Bumpless take-over:
    // I = 5000 − Kp·(0.2 − 0.3) = 7000, first output p + I = −2000 + 7000 = 5000.
    // Then I ← 7000 + Ki·e·dt = 7000 − 40 (no saturation, no back-calculation correction),
    // second output −2000 + 6960 = 4960; third 4920.
    let inp = abs_input([0.3, 0.3, 0.05, 0.05], 20.0, 5000.0);
    let expect = [5000.0, 4960.0, 4920.0];
    for e in expect {
        let o = abs.step(&mut s, &inp, dt);
        assert_abs_diff_eq!(o.pressure_kpa[0], e, epsilon = 1e-6);
        assert_abs_diff_eq!(o.pressure_kpa[1], e, epsilon = 1e-6);
        // Slip below target: the ceiling (driver demand) holds.
        assert_eq!(o.pressure_kpa[2], 5000.0);
        assert!(o.active.iter().all(|a| *a));
        assert_abs_diff_eq!(o.slip[0], 0.3, epsilon = 1e-12);
    }
}

#[test]
fn abs_is_off_below_the_minimum_speed_or_without_demand() {
    let cfg: AbsPidConfig = common::abs_pid_config();
    let abs = AbsPid::new(cfg, None).unwrap();
    let mut s = abs.new_state();
    let o = abs.step(&mut s, &abs_input([0.9; 4], 1.0, 3000.0), 0.002);
    assert_eq!(o.pressure_kpa, [3000.0; 4]);
    assert!(o.active.iter().all(|a| !a));
    let o = abs.step(&mut s, &abs_input([0.9; 4], 20.0, 0.0), 0.002);
    assert_eq!(o.pressure_kpa, [0.0; 4]);
    let o = abs.step(&mut s, &abs_input([0.9; 4], 20.0, -5.0), 0.002);
    assert_eq!(o.pressure_kpa, [0.0; 4]);
}

proptest! {
    /// Whatever the slip history, the command stays within [0, driver demand].
    #[test]
    fn pressure_never_exceeds_the_demand(
        steps in proptest::collection::vec((0.0f64..1.0, 0.0f64..12000.0, 0.0f64..30.0), 1..200)
    ) {
        let cfg: AbsPidConfig = common::abs_pid_config();
        let abs = AbsPid::new(cfg, None).unwrap();
        let rule = RuleAbs::new(common::rule_abs_config()).unwrap();
        let (mut s, mut r) = (abs.new_state(), rule.new_state());
        for (sl, demand, ux) in steps {
            let inp = abs_input([sl, 1.0 - sl, sl * 0.5, 0.2], ux, demand);
            let o = abs.step(&mut s, &inp, 0.002);
            let q = rule.step(&mut r, &inp, 0.002);
            for w in 0..4 {
                prop_assert!(o.pressure_kpa[w] >= 0.0 && o.pressure_kpa[w] <= demand);
                prop_assert!(q.pressure_kpa[w] >= 0.0 && q.pressure_kpa[w] <= demand);
            }
        }
    }
}

#[test]
fn pid_slip_control_releases_more_with_the_fuzzy_track() {
    let sup = FuzzySupervisor::new(common::load_config::<FuzzySupervisorConfig>(
        "fuzzy_supervisor_seed000.toml",
    ))
    .unwrap();
    let mut cfg = seed_form();
    let plain = AbsPid::new(cfg, None).unwrap();
    cfg.fuzzy = true;
    assert_eq!(AbsPid::new(cfg, None), Err(AbsConfigError::FuzzyMissing));
    let shaped = AbsPid::new(cfg, Some(sup.braking)).unwrap();
    let (mut a, mut b) = (plain.new_state(), shaped.new_state());
    let dt = 0.002;
    // Slip above target and rising at 8 1/s (0.016 per 2 ms tick) from 0.22.
    let mut last = (0.0, 0.0, 0.0);
    for k in 0..6 {
        let sl = 0.22 + 0.016 * k as f64;
        let inp = abs_input([sl; 4], 20.0, 8000.0);
        let oa = plain.step(&mut a, &inp, dt);
        let ob = shaped.step(&mut b, &inp, dt);
        assert_eq!(oa.slip_target[0], 0.2);
        last = (oa.pressure_kpa[0], ob.pressure_kpa[0], ob.slip_target[0]);
        if k > 0 {
            assert!(ob.slip_rate[0] > 0.0);
            assert!(ob.fuzzy_track[0] > 0.0);
            assert!(ob.slip_target[0] < 0.2 && ob.slip_target[0] >= 0.1);
        }
    }
    assert!(last.1 < last.0, "shaped {} vs plain {}", last.1, last.0);
    assert!(last.2 < 0.2);
}

#[test]
fn wheel_speed_error_scales_the_loop_with_speed() {
    // Same slip error at two speeds: with `error = "wheel_speed"` the proportional term is
    // Kp·(S* − S)·Ux, i.e. Kp times the wheel-speed error ω·Rw − (1 − S*)·Ux.
    let mut cfg = seed_form();
    cfg.error = SlipError::WheelSpeed;
    cfg.pid.kp = 6000.0;
    let abs = AbsPid::new(cfg, None).unwrap();
    for ux in [20.0, 5.0] {
        let mut s = abs.new_state();
        let inp = abs_input([0.3; 4], ux, 8000.0);
        let o = abs.step(&mut s, &inp, 0.002);
        let wheel_speed_error = inp.wheel_speed_radps[0] * 0.3 - (1.0 - 0.2) * ux;
        assert_abs_diff_eq!(o.pid[0].p, 6000.0 * wheel_speed_error, epsilon = 1e-6);
        assert_abs_diff_eq!(o.pid[0].p, 6000.0 * (0.2 - 0.3) * ux, epsilon = 1e-6);
    }
    // Below the minimum speed the weight is held at it (the ABS is off there anyway).
    let mut s = abs.new_state();
    let o = abs.step(&mut s, &abs_input([0.3; 4], 1.0, 8000.0), 0.002);
    assert_eq!(o.pressure_kpa, [8000.0; 4]);
}

#[test]
fn slip_target_follows_the_identified_surface() {
    let cfg: AbsPidConfig = common::abs_pid_config();
    let sc = cfg
        .slip_schedule
        .expect("the seed 000 config schedules the target");
    // Interpolation, held outside the breakpoints.
    assert_eq!(sc.target(0.0), sc.slip[0]);
    assert_eq!(sc.target(100.0), sc.slip[3]);
    let mid = 0.5 * (sc.decel_mps2[1] + sc.decel_mps2[2]);
    assert_abs_diff_eq!(
        sc.target(mid),
        0.5 * (sc.slip[1] + sc.slip[2]),
        epsilon = 1e-12
    );
    let abs = AbsPid::new(cfg, None).unwrap();
    let mut s = abs.new_state();
    let dt = 0.002;
    // Slips below target, demand ramping: no wheel regulates, the target is the seed's 0.2.
    let mut ux = 20.0;
    for _ in 0..20 {
        let o = abs.step(&mut s, &abs_input([0.05; 4], ux, 6000.0), dt);
        assert!(!o.scheduled);
        assert_eq!(o.slip_target, [0.2; 4]);
        assert_eq!(o.pressure_kpa, [6000.0; 4]);
        ux -= 2.0 * dt;
    }
    // Slip beyond the target: the wheels regulate (command below the demand); the car
    // decelerates at 2 m/s² (a snow-like surface), so the target moves to the schedule's
    // value there, scaled on the rear axle.
    let mut last = None;
    for _ in 0..200 {
        let o = abs.step(&mut s, &abs_input([0.3; 4], ux, 6000.0), dt);
        ux -= 2.0 * dt;
        last = Some(o);
    }
    let o = last.unwrap();
    assert!(o.scheduled);
    assert_abs_diff_eq!(o.decel_mps2, 2.0, epsilon = 0.05);
    let front = sc.target(o.decel_mps2);
    assert_abs_diff_eq!(o.slip_target[0], front, epsilon = 1e-12);
    assert_abs_diff_eq!(
        o.slip_target[3],
        front * sc.rear_slip_scale,
        epsilon = 1e-12
    );
    assert!(o.pressure_kpa.iter().all(|p| *p < 6000.0));
    // A schedule outside the target clamps is rejected, naming the key.
    let mut bad: AbsPidConfig = common::abs_pid_config();
    if let Some(sc) = bad.slip_schedule.as_mut() {
        sc.slip[3] = 0.5;
    }
    let e = AbsPid::new(bad, None).unwrap_err();
    assert_eq!(e, AbsConfigError::SlipSchedule);
    assert!(e.to_string().starts_with("abs.slip_schedule"));
}

fn rule_cfg() -> RuleAbsConfig {
    RuleAbsConfig {
        wheel_radius_m: 0.3,
        min_speed_mps: 2.0,
        decel_threshold_mps2: 16.0,
        accel_threshold_mps2: 5.0,
        accel_high_threshold_mps2: 30.0,
        slip_threshold: 0.15,
        deep_slip_threshold: 0.3,
        build_rate_kpa_per_s: 100_000.0,
        slow_build_rate_kpa_per_s: 4000.0,
        release_rate_kpa_per_s: 150_000.0,
        wheel_accel_filter_s: 0.0,
        wheel_speed_filter_s: 0.0,
        rebuild_fraction: 0.0,
    }
}

#[test]
fn rule_based_cycle_hand_case() {
    let abs = RuleAbs::new(rule_cfg()).unwrap();
    let mut s = abs.new_state();
    let ux = 20.0;
    let demand = 8000.0;
    // (wheel circumferential speed ω·Rw, dt, phase, pressure, why)
    let script: [(f64, f64, AbsPhase, f64); 9] = [
        // braking starts: the driver's pressure
        (20.0, 0.01, AbsPhase::Build, 8000.0),
        // a_w = (19.8 − 20)/0.01 = −20 ≤ −16: hold
        (19.8, 0.01, AbsPhase::Hold, 8000.0),
        // S = 0.2 > 0.15: release, 8000 − 150000·0.01
        (16.0, 0.01, AbsPhase::Release, 6500.0),
        // a_w = −10 > −16: hold after release
        (15.9, 0.01, AbsPhase::HoldAfterRelease, 6500.0),
        // a_w = +10 (≥ +a) and S = 0.2: keep holding
        (16.0, 0.01, AbsPhase::HoldAfterRelease, 6500.0),
        // a_w = +4 < +a, S = 0.14 ≤ 0.15: slow build, 6500 + 4000·0.3 = 7700
        (17.2, 0.3, AbsPhase::SlowBuild, 7700.0),
        // still slow build: 7700 + 4000·0.1 = 8100 → clamped at the demand
        (17.2, 0.1, AbsPhase::SlowBuild, 8000.0),
        // reached the demand: build
        (17.2, 0.1, AbsPhase::Build, 8000.0),
        // a_w = (14 − 17.2)/0.1 = −32 and S = 0.3: release directly, 8000 − 15000
        (14.0, 0.1, AbsPhase::Release, 0.0),
    ];
    for (k, (vw, dt, phase, p)) in script.into_iter().enumerate() {
        let inp = AbsInput {
            wheel_speed_radps: [vw / 0.3; 4],
            reference_speed_mps: ux,
            driver_demand_kpa: [demand; 4],
        };
        let o = abs.step(&mut s, &inp, dt);
        assert_eq!(o.phase[0], phase, "tick {k}");
        assert_abs_diff_eq!(o.pressure_kpa[0], p, epsilon = 1e-9);
    }
    // Releasing the pedal ends the cycle.
    let o = abs.step(
        &mut s,
        &AbsInput {
            wheel_speed_radps: [14.0 / 0.3; 4],
            reference_speed_mps: ux,
            driver_demand_kpa: [0.0; 4],
        },
        0.01,
    );
    assert_eq!(o.phase, [AbsPhase::Inactive; 4]);
    assert_eq!(o.pressure_kpa, [0.0; 4]);
}

#[test]
fn rule_based_rebuilds_fast_only_up_to_the_remembered_release_pressure() {
    let mut cfg = rule_cfg();
    cfg.rebuild_fraction = 0.9;
    let abs = RuleAbs::new(cfg).unwrap();
    let mut s = abs.new_state();
    let step = |s: &mut _, vw: f64, dt: f64| {
        abs.step(
            s,
            &AbsInput {
                wheel_speed_radps: [vw / 0.3; 4],
                reference_speed_mps: 20.0,
                driver_demand_kpa: [8000.0; 4],
            },
            dt,
        )
    };
    step(&mut s, 20.0, 0.01);
    step(&mut s, 16.0, 0.01); // S 0.2 > λ1: release from 8000, to 6500
    step(&mut s, 15.9, 0.01); // hold after release
    // a_w = (16.5 − 15.9)/0.01 = +60 ≥ +A: re-build at the fast rate, 6500 + 1000, but only
    // up to 0.9 × 8000 = 7200 (the pressure the release began at, times the fraction) ...
    let o = step(&mut s, 16.5, 0.01);
    assert_eq!(o.phase[3], AbsPhase::SlowBuild);
    assert_abs_diff_eq!(o.pressure_kpa[3], 7200.0, epsilon = 1e-9);
    // ... then at the slow rate: 7200 + 4000·0.01 (S = 0.14 ≤ λ1).
    let o = step(&mut s, 17.2, 0.01);
    assert_eq!(o.phase[3], AbsPhase::SlowBuild);
    assert_abs_diff_eq!(o.pressure_kpa[3], 7240.0, epsilon = 1e-9);
    // Without the memory (fraction 0) the whole re-build is slow: 6500 + 40.
    let abs = RuleAbs::new(rule_cfg()).unwrap();
    let mut s = abs.new_state();
    let step = |s: &mut _, vw: f64| {
        abs.step(
            s,
            &AbsInput {
                wheel_speed_radps: [vw / 0.3; 4],
                reference_speed_mps: 20.0,
                driver_demand_kpa: [8000.0; 4],
            },
            0.01,
        )
    };
    for vw in [20.0, 16.0, 15.9] {
        step(&mut s, vw);
    }
    let o = step(&mut s, 16.5);
    assert_eq!(o.phase[3], AbsPhase::SlowBuild);
    assert_abs_diff_eq!(o.pressure_kpa[3], 6540.0, epsilon = 1e-9);
}

#[test]
fn rule_based_releases_a_wheel_that_slides_into_lock_slower_than_the_decel_threshold() {
    // After a release the wheel keeps losing speed at −10 m/s² (gentler than −a = 16): with
    // the deep-slip rule it is released again once S passes λ2 = 0.3; with λ2 out of reach
    // (0.99) the hold goes on while the wheel slides to 95 % slip — the lock the rule prevents.
    let run = |deep: f64| {
        let mut cfg = rule_cfg();
        cfg.deep_slip_threshold = deep;
        let abs = RuleAbs::new(cfg).unwrap();
        let mut s = abs.new_state();
        let mut trace = Vec::new();
        // (ω·Rw, dt): build, release at S = 0.2, hold (a_w = −10), then −1 m/s per 0.1 s.
        let mut script = vec![(20.0, 0.01), (16.0, 0.01), (15.9, 0.01)];
        script.extend((1..=15).map(|k| ((15.9 - f64::from(k)).max(0.0), 0.1)));
        for (vw, dt) in script {
            let o = abs.step(
                &mut s,
                &AbsInput {
                    wheel_speed_radps: [vw / 0.3; 4],
                    reference_speed_mps: 20.0,
                    driver_demand_kpa: [8000.0; 4],
                },
                dt,
            );
            trace.push((vw, o.phase[0], o.pressure_kpa[0]));
        }
        trace
    };
    let with = run(0.3);
    assert_eq!(with[1].1, AbsPhase::Release);
    assert_eq!(with[2].1, AbsPhase::HoldAfterRelease);
    // ω·Rw 13.9 is S = 0.305 > λ2 with a_w = −10 < +a: the first such tick releases.
    let again = with
        .iter()
        .skip(2)
        .position(|&(_, ph, _)| ph == AbsPhase::Release)
        .map(|k| k + 2)
        .expect("released again");
    assert_abs_diff_eq!(with[again].0, 13.9, epsilon = 1e-9);
    assert!(with[again].2 < 6500.0);
    let without = run(0.99);
    assert!(
        without[2..]
            .iter()
            .all(|&(_, ph, p)| ph == AbsPhase::HoldAfterRelease && p == 6500.0),
        "{without:?}"
    );
    // Held at 6500 kPa down to ω·Rw = 0.9 m/s at 20 m/s: 95 % slip.
    assert!(without.last().unwrap().0 < 1.0);
}

#[test]
fn levelling_hysteresis_hand_case() {
    let cfg = LevellingConfig {
        target_height_m: [0.0; 4],
        deadband_m: 0.003,
        activation_band_m: 0.008,
        gain_per_m: 100.0,
        height_filter_s: 0.0,
        standstill_speed_mps: 0.2,
        standstill_settle_s: 1.5,
    };
    let lv = Levelling::new(cfg).unwrap();
    let mut s = lv.new_state();
    // (height, valve): idle inside the band; active beyond it; stays active down to the
    // deadband; exhaust when too high (clamped).
    let script = [
        (-0.005, 0.0),
        (-0.010, 1.0),
        (-0.006, 0.6),
        (-0.004, 0.4),
        (-0.002, 0.0),
        (-0.006, 0.0),
        (0.020, -1.0),
    ];
    for (h, valve) in script {
        let o = lv.step(
            &mut s,
            &LevellingInput {
                ride_height_m: [h, h, h, h],
                ..LevellingInput::default()
            },
            0.01,
        );
        assert_abs_diff_eq!(o.valve_command[0], valve, epsilon = 1e-12);
        assert_eq!(o.active[0], valve != 0.0);
    }
}

#[test]
fn levelling_holds_while_braking_and_resumes_after_settling_at_a_standstill() {
    let cfg: LevellingConfig = common::load_config("air_levelling.toml");
    let (v_stand, settle) = (cfg.standstill_speed_mps, cfg.standstill_settle_s);
    assert!(v_stand > 0.0 && settle > 0.0);
    let lv = Levelling::new(cfg).unwrap();
    let dt = 0.01;
    // 20 mm low: far outside the activation band, the valve fills.
    let low = |braking: bool, speed_mps: f64| LevellingInput {
        ride_height_m: [-0.02; 4],
        braking,
        speed_mps,
    };
    let mut s = lv.new_state();
    let o = lv.step(&mut s, &low(false, 10.0), dt);
    assert!(o.valve_command[0] > 0.0 && !o.brake_hold, "{o:?}");
    // Braking while moving, or with an unknown speed: held, valves closed, for any time.
    for speed in [10.0, 2.0 * v_stand, f64::NAN] {
        for _ in 0..500 {
            let o = lv.step(&mut s, &low(true, speed), dt);
            assert!(
                o.brake_hold && o.valve_command == [0.0; 4],
                "{speed}: {o:?}"
            );
        }
    }
    // Standing on the brake: held for the settling time, then levelling again.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let settle_ticks = (settle / dt).round() as usize;
    let mut first_open = None;
    for k in 0..settle_ticks + 10 {
        let o = lv.step(&mut s, &low(true, 0.5 * v_stand), dt);
        if o.valve_command[0] > 0.0 && first_open.is_none() {
            first_open = Some(k);
        }
        assert_eq!(o.brake_hold, o.valve_command == [0.0; 4], "{k}: {o:?}");
    }
    let k = first_open.expect("levels at a standstill after settling");
    assert!(
        k + 1 >= settle_ticks && k <= settle_ticks + 1,
        "opened at tick {k}"
    );
    // Moving off with the brake still pressed holds again at once.
    let o = lv.step(&mut s, &low(true, 2.0 * v_stand), dt);
    assert!(o.brake_hold && o.valve_command == [0.0; 4]);
    // A bad parameter is named.
    let mut bad = cfg;
    bad.standstill_settle_s = -1.0;
    assert_eq!(Levelling::new(bad), Err(AbsConfigError::StandstillSettle));
    let mut bad = cfg;
    bad.standstill_speed_mps = f64::NAN;
    let e = Levelling::new(bad).unwrap_err();
    assert_eq!(e, AbsConfigError::StandstillSpeed);
    assert!(e.to_string().starts_with("levelling.standstill_speed_mps"));
}

#[test]
fn levelling_filter_is_the_first_order_step_response() {
    let mut cfg: LevellingConfig = common::load_config("air_levelling.toml");
    cfg.height_filter_s = 1.0;
    let lv = Levelling::new(cfg).unwrap();
    let mut s = lv.new_state();
    lv.step(&mut s, &LevellingInput::default(), 0.1);
    for n in 1..=50 {
        let o = lv.step(
            &mut s,
            &LevellingInput {
                ride_height_m: [0.01; 4],
                ..LevellingInput::default()
            },
            0.1,
        );
        let analytic = 0.01 * (1.0 - (-0.1 * n as f64).exp());
        assert_abs_diff_eq!(o.filtered_height_m[2], analytic, epsilon = 1e-15);
    }
}

#[test]
fn configs_load_and_validation_names_the_parameter() {
    RuleAbs::new(common::rule_abs_config()).unwrap();
    Levelling::new(common::load_config("air_levelling.toml")).unwrap();
    let mut c = rule_cfg();
    c.slow_build_rate_kpa_per_s = 2e5;
    let e = RuleAbs::new(c).unwrap_err();
    assert_eq!(e, AbsConfigError::SlowBuildRate);
    assert!(e.to_string().starts_with("abs.slow_build_rate_kpa_per_s"));
    let mut p = seed_form();
    p.slip_target_max = 0.15;
    assert_eq!(AbsPid::new(p, None), Err(AbsConfigError::SlipTargetRange));
    let mut p: AbsPidConfig = common::abs_pid_config();
    p.pid.kp = -1.0;
    let e = AbsPid::new(p, None).unwrap_err();
    assert_eq!(e.to_string(), "abs.pid: pid.kp: must be finite and >= 0");
    let mut l: LevellingConfig = common::load_config("air_levelling.toml");
    l.deadband_m = 0.01;
    assert_eq!(Levelling::new(l), Err(AbsConfigError::Deadband));
    let mut p: AbsPidConfig = common::abs_pid_config();
    p.pressure_rate_kpa_per_s = -1.0;
    let e = AbsPid::new(p, None).unwrap_err();
    assert_eq!(e, AbsConfigError::PressureRate);
    assert!(e.to_string().starts_with("abs.pressure_rate_kpa_per_s"));
    let mut p: AbsPidConfig = common::abs_pid_config();
    if let Some(sc) = p.slip_schedule.as_mut() {
        sc.identify_slip = 1.0;
    }
    let e = AbsPid::new(p, None).unwrap_err();
    assert_eq!(e, AbsConfigError::IdentifySlip);
    assert!(e.to_string().starts_with("abs.slip_schedule.identify_slip"));
    // Above the target the wheels hold before identification: never reached, refused; at the
    // target it loads.
    let mut p: AbsPidConfig = common::abs_pid_config();
    let target = p.slip_target;
    let sc = p
        .slip_schedule
        .as_mut()
        .expect("the seed 000 file has a schedule");
    sc.identify_slip = target + 0.01;
    assert_eq!(AbsPid::new(p, None), Err(AbsConfigError::IdentifySlip));
    p.slip_schedule.as_mut().unwrap().identify_slip = target;
    assert!(AbsPid::new(p, None).is_ok());
    let mut c = rule_cfg();
    c.wheel_speed_filter_s = f64::NAN;
    assert_eq!(RuleAbs::new(c), Err(AbsConfigError::Filter));
    let mut c = rule_cfg();
    c.deep_slip_threshold = 0.1;
    let e = RuleAbs::new(c).unwrap_err();
    assert_eq!(e, AbsConfigError::DeepSlipThreshold);
    assert!(e.to_string().starts_with("abs.deep_slip_threshold"));
    let mut c = rule_cfg();
    c.rebuild_fraction = 1.5;
    let e = RuleAbs::new(c).unwrap_err();
    assert_eq!(e, AbsConfigError::RebuildFraction);
    assert!(e.to_string().starts_with("abs.rebuild_fraction"));
}

/// The seed form with a command rate limit of 200 kPa/ms (400 kPa per 2 ms tick).
fn rate_limited(rate_kpa_per_s: f64) -> AbsPid {
    let mut cfg = seed_form();
    cfg.pressure_rate_kpa_per_s = rate_kpa_per_s;
    AbsPid::new(cfg, None).unwrap()
}

#[test]
fn the_command_rate_limit_is_inside_the_loop_so_the_pid_tracks_what_is_sent() {
    let dt = 0.002;
    let step = 200_000.0 * dt;
    // Slip 0.05 (below the 0.2 target: the command sits at the 8000 kPa demand), then from
    // tick 10 slip 0.5: the PID asks for a 9000 kPa drop at once.
    let slips = |k: usize| if k < 10 { 0.05 } else { 0.5 };
    let law = rate_limited(200_000.0);
    let mut s = law.new_state();
    let mut prev = 8000.0;
    let mut gap_inside = 0.0;
    for k in 0..40 {
        let o = law.step(&mut s, &abs_input([slips(k); 4], 20.0, 8000.0), dt);
        let p = o.pressure_kpa[0];
        assert!((p - prev).abs() <= step + 1e-9, "tick {k}: {prev} → {p}");
        if k == 10 {
            assert_abs_diff_eq!(p, 8000.0 - step, epsilon = 1e-9);
            assert!(o.rate_limited[0]);
        }
        if k == 20 {
            gap_inside = o.pid[0].unsaturated - p;
        }
        prev = p;
    }
    // Back-calculation sees the window, so after a few ticks the PID's own output is the
    // command that was sent (within one tick's step).
    assert!(
        gap_inside.abs() < step,
        "inside: PID {gap_inside} kPa off the command"
    );
    // The same PID without the limit, slewed outside the law (as the safety gate alone did):
    // it believes its 0 kPa went out while the slew still applies thousands of kPa, so its
    // integrator runs on a command that never reached the wheel.
    let free = rate_limited(0.0);
    let mut f = free.new_state();
    let mut applied = 8000.0;
    let mut gap_outside = 0.0;
    for k in 0..40 {
        let o = free.step(&mut f, &abs_input([slips(k); 4], 20.0, 8000.0), dt);
        applied = o.pressure_kpa[0].clamp(applied - step, applied + step);
        if k == 20 {
            gap_outside = o.pressure_kpa[0] - applied;
        }
    }
    assert!(
        gap_outside < -3000.0,
        "outside: PID {gap_outside} kPa off the command"
    );
}

#[test]
fn the_reference_speed_between_frames_is_extrapolated_and_its_rate_is_per_frame() {
    // The car decelerates at 8 m/s²; VEHICLE_REF brings a new speed every 5th 2 ms tick
    // (10 ms), held in between (a staircase). The wheels hold slip 0.1 of the true speed.
    let cfg: AbsPidConfig = common::abs_pid_config();
    let sc = cfg.slip_schedule.unwrap();
    let abs = AbsPid::new(cfg, None).unwrap();
    let mut s = abs.new_state();
    let dt = 0.002;
    let (v0, a) = (20.0, 8.0);
    let mut worst_decel: f64 = 0.0;
    let mut worst_slip: f64 = 0.0;
    for k in 0..400 {
        let t = k as f64 * dt;
        let held = v0 - a * ((k / 5 * 5) as f64 * dt);
        let truth = v0 - a * t;
        let inp = AbsInput {
            wheel_speed_radps: [0.9 * truth / 0.3; 4],
            reference_speed_mps: held,
            driver_demand_kpa: [0.0; 4],
        };
        let o = abs.step(&mut s, &inp, dt);
        // After ten filter time constants the start-up transient is below 1e-3 m/s².
        if t > 10.0 * sc.decel_filter_s {
            worst_decel = worst_decel.max((o.decel_mps2 - a).abs());
            worst_slip = worst_slip.max((o.slip[0] - 0.1).abs());
        }
    }
    // Per frame the rate is exact; between frames the speed is bridged along it.
    assert!(worst_decel < 1e-3, "decel error {worst_decel}");
    assert!(worst_slip < 1e-4, "slip error {worst_slip}");
    // Against the held value the slip saws by a·(4 ticks)/Ux: 0.064/13.7 ≈ 0.004 at the end.
    let held_slip = slip(0.9 * (v0 - a * 0.798) / 0.3, 0.3, v0 - a * 0.790, 2.0);
    assert!((held_slip - 0.1).abs() > 3e-3, "{held_slip}");
}

#[test]
fn the_pedal_ramp_does_not_identify_the_surface() {
    // During the ramp the command trails the demand (back-calculation lag) with the slip far
    // below the peak: no identification, the target stays the seed's 0.2.
    let cfg: AbsPidConfig = common::abs_pid_config();
    let identify = cfg.slip_schedule.unwrap().identify_slip;
    let abs = AbsPid::new(cfg, None).unwrap();
    let mut s = abs.new_state();
    let dt = 0.002;
    let mut ux = 21.6;
    for k in 1..=100 {
        let demand = 50_000.0 * k as f64 * dt; // 0 → 10 MPa in 0.2 s
        let sl = 0.15 * k as f64 / 100.0; // slip rising to 0.15 < identify_slip
        let o = abs.step(&mut s, &abs_input([sl; 4], ux, demand), dt);
        assert!(!o.scheduled, "tick {k}");
        assert_eq!(o.slip_target, [0.2; 4]);
        ux -= 3.0 * dt;
    }
    // At the identification slip with the command below the demand: identified.
    let mut scheduled = false;
    for _ in 0..10 {
        let o = abs.step(&mut s, &abs_input([identify + 0.05; 4], ux, 10_000.0), dt);
        scheduled |= o.scheduled;
        ux -= 3.0 * dt;
    }
    assert!(scheduled);
}

/// Gaussian samples from a fixed-seed xorshift generator (Box–Muller).
fn gaussian(seed: &mut u64) -> f64 {
    let mut next = || {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (u1, u2) = (next().max(1e-300), next());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn the_rule_based_cycle_filters_wheel_speed_noise() {
    // A wheel rolling steadily at 5 % slip with 0.5 rad/s of white wheel-speed noise (the
    // sweep's noisy sensor): nothing calls for a release. With the shipped filters the cycle
    // keeps building; with the derivative filter alone the noise reads as ≈ 27 m/s² RMS of
    // wheel acceleration and the cycle releases a large share of the time.
    let shipped = common::rule_abs_config();
    let mut raw = shipped;
    raw.wheel_speed_filter_s = 0.0;
    raw.wheel_accel_filter_s = 0.005;
    let run = |cfg: RuleAbsConfig| {
        let abs = RuleAbs::new(cfg).unwrap();
        let mut st = abs.new_state();
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let (mut releasing, mut accel_sq) = (0usize, 0.0);
        let n = 2000;
        for _ in 0..n {
            let w = 0.95 * 20.0 / cfg.wheel_radius_m + 0.5 * gaussian(&mut seed);
            let o = abs.step(
                &mut st,
                &AbsInput {
                    wheel_speed_radps: [w; 4],
                    reference_speed_mps: 20.0,
                    driver_demand_kpa: [8000.0; 4],
                },
                0.002,
            );
            releasing += usize::from(o.phase[0] == AbsPhase::Release);
            accel_sq += o.wheel_accel_mps2[0].powi(2);
        }
        (releasing as f64 / n as f64, (accel_sq / n as f64).sqrt())
    };
    let (rel_raw, rms_raw) = run(raw);
    let (rel, rms) = run(shipped);
    println!(
        "unfiltered: {rms_raw:.1} m/s² RMS, releasing {rel_raw:.3}; filtered: {rms:.1} m/s², {rel:.3}"
    );
    assert!(
        rms_raw > 20.0 && rel_raw > 0.05,
        "raw: {rms_raw} m/s², {rel_raw}"
    );
    assert!(
        rms < 0.55 * rms_raw && rms < shipped.decel_threshold_mps2 / 1.5,
        "filtered: {rms} m/s²"
    );
    assert!(rel < 0.2 * rel_raw, "filtered: releasing {rel} of the time");
}

/// A NaN reference speed is no frame: the surface estimate (the reference's deceleration)
/// is held through it, not read as a sudden stop.
#[test]
fn a_nan_reference_speed_does_not_move_the_deceleration_estimate() {
    let abs = AbsPid::new(common::abs_pid_config(), None).unwrap();
    let mut s = abs.new_state();
    let (decel, dt) = (8.0, 0.002);
    let mut ux = 20.0;
    let mut before = 0.0;
    for k in 0..400 {
        // Frames every 10 ms, held in between (as VEHICLE_REF arrives).
        if k % 5 == 0 {
            ux = 20.0 - decel * f64::from(k) * dt;
        }
        let r = if k == 300 { f64::NAN } else { ux };
        let o = abs.step(&mut s, &abs_input([0.1; 4], r, 8000.0), dt);
        if k == 299 {
            before = o.decel_mps2;
        }
        if k >= 300 {
            assert!(
                (o.decel_mps2 - before).abs() < 0.5 * decel,
                "tick {k}: {} m/s² after {before}",
                o.decel_mps2
            );
        }
    }
    assert!((before - decel).abs() < 1.0, "steady estimate {before}");
}
