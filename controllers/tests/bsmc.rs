//! BSMC (seed 001): the law checked against the plant's own dynamics (the sliding variable
//! obeys `ṡ = −c2·s − η·sat(s/φ)`), the reference polynomial, and the closed loop with the
//! plant's nonlinear quarter, half and full cars on seed 001's bump against the passive car,
//! with the three constraints checked on every tick.

mod common;

use approx::assert_relative_eq;
use controllers::Controller;
use controllers::bsmc::{
    Bsmc, BsmcAxis, BsmcConfig, BsmcConfigError, BsmcInput, FullBsmc, HalfBsmc, QuarterBsmc,
    QuinticReference, TireLoadFeedback,
};
use nalgebra::SVector;
use plant::integrate::Stepper;
use plant::models::{FullCar, HalfCar, Input, Model, NonlinearQuarterCar, Outputs};

const DT: f64 = common::LOOP_PERIOD_S;
/// Plant integration step of the closed-loop tests (the fastest seed-001 mode, wheel hop at
/// about 60 rad/s, gives |λ·h| ≈ 0.03).
const PLANT_STEP_S: f64 = 5e-4;
/// Seed 001's bump enters at 3 s and lasts 0.25 s at 20 m/s; the rear axle follows 0.13 s
/// later. The record runs from just before it to 1.5 s after.
const RECORD_FROM_S: f64 = 2.9;
const T_END_S: f64 = 4.5;

fn quarter_config() -> BsmcConfig {
    common::load_config("bsmc_seed001_quarter.toml")
}
fn half_config() -> BsmcConfig {
    common::load_config("bsmc_seed001_half.toml")
}
fn full_config() -> BsmcConfig {
    common::load_config("bsmc_seed001_full.toml")
}

/// Worst constraint ratios over a run, and whether every tick satisfied all three.
#[derive(Debug, Default, Clone, Copy)]
struct Worst {
    demand: f64,
    force: f64,
    travel: f64,
    tire: f64,
    all_ok: bool,
    saturated_ticks: usize,
}

/// Runs a BSMC on `model` over seed 001's bump; returns the trace and the worst constraint
/// ratios the controller reported.
fn run<const D: usize, const C: usize, M: Model<N> + Clone, const N: usize>(
    ctl: &Bsmc<D, C>,
    model: &M,
    wheelbase_m: f64,
    input: impl Fn(&Outputs) -> BsmcInput<D, C>,
) -> (common::Trace, Worst) {
    let road = common::road("seed001_bump.toml", wheelbase_m);
    let mut st = ctl.new_state();
    let mut w = Worst {
        all_ok: true,
        ..Worst::default()
    };
    let trace = common::simulate(model, &road, PLANT_STEP_S, DT, T_END_S, 0.0, |o, u| {
        let out = ctl.step(&mut st, &input(o), DT);
        let c = &out.constraints;
        for i in 0..C {
            w.demand = w.demand.max(c.demand_ratio[i]);
            w.force = w.force.max(c.force_ratio[i]);
            w.travel = w.travel.max(c.travel_ratio[i]);
            w.tire = w.tire.max(c.tire_load_ratio[i]);
        }
        w.all_ok &= c.all_ok();
        w.saturated_ticks += usize::from(out.saturated);
        u.force_n = out.plant_forces_n();
    });
    (trace, w)
}

fn passive<M: Model<N> + Clone, const N: usize>(model: &M, wheelbase_m: f64) -> common::Trace {
    let road = common::road("seed001_bump.toml", wheelbase_m);
    common::simulate(model, &road, PLANT_STEP_S, DT, T_END_S, 0.0, |_, _| {})
}

/// Largest ratio |ΔFz|/Fz,static over the used corners, from the plant's own tire forces.
fn plant_tire_ratio(t: &common::Trace) -> f64 {
    t.outputs.iter().fold(0.0, |m, o| {
        (0..4)
            .filter(|&i| o.corner_used[i])
            .map(|i| {
                (o.tire_force_n[i] - o.static_tire_force_n[i]).abs() / o.static_tire_force_n[i]
            })
            .fold(m, f64::max)
    })
}

fn report(name: &str, a: &common::Trace, p: &common::Trace, w: &Worst) {
    let acc = |t: &common::Trace| t.peak_after(RECORD_FROM_S, |o| o.heave_accel_mps2);
    let heave = |t: &common::Trace| t.peak_after(RECORD_FROM_S, |o| o.heave_m);
    let pitch = |t: &common::Trace| t.peak_after(RECORD_FROM_S, |o| o.pitch_rad);
    println!(
        "{name}: peak heave {:.4} m (passive {:.4}), peak heave acceleration {:.3} m/s² \
         (passive {:.3}), peak pitch {:.4} rad (passive {:.4}); constraints: force demand \
         {:.3}·u_max (applied {:.3}, {} saturated ticks), travel {:.3}·d_max, tire load {:.3} \
         (passive {:.3})",
        heave(a),
        heave(p),
        acc(a),
        acc(p),
        pitch(a),
        pitch(p),
        w.demand,
        w.force,
        w.saturated_ticks,
        w.travel,
        w.tire,
        plant_tire_ratio(p),
    );
}

#[test]
fn quarter_car_beats_passive_within_the_three_constraints() {
    let params = common::seed001_quarter();
    let ctl = QuarterBsmc::quarter(quarter_config(), &params).unwrap();
    let car = NonlinearQuarterCar::new(&params).unwrap();
    let (a, w) = run(&ctl, &car, 0.0, BsmcInput::quarter);
    let p = passive(&car.passive(), 0.0);
    report("quarter car", &a, &p, &w);
    let acc = |t: &common::Trace| t.peak(|o| o.heave_accel_mps2);
    let heave = |t: &common::Trace| t.peak(|o| o.heave_m);
    assert!(heave(&a) < 0.1 * heave(&p));
    assert!(acc(&a) < 0.1 * acc(&p));
    assert!(w.all_ok, "{w:?}");
    // The controller's constraint report agrees with the plant.
    assert!(a.peak(|o| o.actuator_force_n[0]) <= ctl.force_limit_n());
    assert!(a.peak(|o| o.deflection_m[0]) <= w.travel * ctl.travel_limit_m() + 1e-3);
    assert!(plant_tire_ratio(&a) < 1.0);
}

#[test]
fn half_car_beats_passive_within_the_three_constraints() {
    let params = common::seed001_half();
    let ctl = HalfBsmc::half(half_config(), &params).unwrap();
    let car = HalfCar::new(&params).unwrap();
    let wb = params.body.cg_to_front_m + params.body.cg_to_rear_m;
    let (a, w) = run(&ctl, &car, wb, BsmcInput::half);
    let p = passive(&car.passive(), wb);
    report("half car", &a, &p, &w);
    let acc = |t: &common::Trace| t.peak(|o| o.heave_accel_mps2);
    let heave = |t: &common::Trace| t.peak(|o| o.heave_m);
    let pitch = |t: &common::Trace| t.peak(|o| o.pitch_rad);
    assert!(heave(&a) < 0.1 * heave(&p));
    assert!(acc(&a) < 0.1 * acc(&p));
    assert!(pitch(&a) < 0.1 * pitch(&p));
    assert!(w.all_ok, "{w:?}");
    // Each axle's two plant corners carry half the axle force, within the axle limit.
    assert!(a.peak(|o| o.actuator_force_n[0] + o.actuator_force_n[1]) <= ctl.force_limit_n());
    assert!(plant_tire_ratio(&a) < 1.0);
}

#[test]
fn full_car_beats_passive_within_the_three_constraints() {
    let params = common::seed001_full();
    let ctl = FullBsmc::full(full_config(), &params).unwrap();
    let car = FullCar::new(&params).unwrap();
    let wb = params.body.cg_to_front_m + params.body.cg_to_rear_m;
    let (a, w) = run(&ctl, &car, wb, BsmcInput::full);
    let p = passive(&car.passive(), wb);
    report("full car (with tire-load feedback)", &a, &p, &w);
    let acc = |t: &common::Trace| t.peak(|o| o.heave_accel_mps2);
    let heave = |t: &common::Trace| t.peak(|o| o.heave_m);
    let pitch = |t: &common::Trace| t.peak(|o| o.pitch_rad);
    // Less isolation than the quarter and half car: the tire-load feedback that keeps the
    // wheels on the road pushes the body with the same force, and the corners saturate (the
    // demand, cancellation of the stiffer dampers plus that term, reaches about twice u_max
    // on the bump). Measured:
    // about a fifth of the passive peak heave, 55 % of its peak acceleration, a third of its
    // peak pitch.
    assert!(heave(&a) < 0.25 * heave(&p));
    assert!(acc(&a) < 0.6 * acc(&p));
    assert!(pitch(&a) < 0.5 * pitch(&p));
    assert!(w.all_ok, "{w:?}");
    assert!(a.outputs.iter().all(|o| {
        o.actuator_force_n
            .iter()
            .all(|f| f.abs() <= ctl.force_limit_n())
    }));
    assert!(plant_tire_ratio(&a) < 1.0);
    // The passive car itself exceeds the tire constraint on this bump.
    assert!(plant_tire_ratio(&p) > 1.0);
}

#[test]
fn full_car_without_tire_load_feedback_violates_the_tire_constraint() {
    // Why the full car's configuration adds the tire-load feedback: with the seed's law
    // alone the wheels are left on their undamped tires and the constraint check flags it.
    let params = common::seed001_full();
    let cfg = BsmcConfig {
        tire_load_feedback: None,
        ..full_config()
    };
    let ctl = FullBsmc::full(cfg, &params).unwrap();
    let car = FullCar::new(&params).unwrap();
    let wb = params.body.cg_to_front_m + params.body.cg_to_rear_m;
    let (a, w) = run(&ctl, &car, wb, BsmcInput::full);
    println!(
        "full car, seed law only: tire load ratio {:.3} (plant {:.3}), travel {:.3}, demand {:.3}",
        w.tire,
        plant_tire_ratio(&a),
        w.travel,
        w.demand
    );
    assert!(!w.all_ok);
    assert!(w.tire > 1.0);
    assert!(plant_tire_ratio(&a) > 1.0);
    // The body is still isolated far better than passive.
    let p = passive(&car.passive(), wb);
    assert!(a.peak(|o| o.heave_m) < 0.2 * p.peak(|o| o.heave_m));
}

#[test]
fn tire_load_rate_is_formed_between_new_samples_of_a_held_load() {
    // The bus-side observer refreshes the tire load with each wheel-acceleration frame, slower
    // than the loop, and holds it in between. A ramp ΔFz = r·t held over three ticks must give
    // the ramp's rate on every tick once a new sample has arrived (a per-tick difference would
    // give 3·r on the new-sample ticks and 0 on the held ones), the same as the ramp fresh on
    // every tick. When the load then stays constant, the rate is held for at most
    // `sample_hold_max_s` and is zero after it.
    let params = common::seed001_full();
    let (kp, kd, hold_max_ticks) = (0.5, 0.01, 10_usize);
    #[allow(clippy::cast_precision_loss)]
    let hold_max_s = hold_max_ticks as f64 * DT;
    let cfg = BsmcConfig {
        tire_load_feedback: Some(TireLoadFeedback {
            load_gain: kp,
            load_rate_gain_s: kd,
            rate_filter_s: 0.0,
            sample_hold_max_s: hold_max_s,
        }),
        ..full_config()
    };
    let ctl = FullBsmc::full(cfg, &params).unwrap();
    let slopes = [1.0e4, -2.0e4, 5.0e3, 0.0];
    let ramp_ticks = 30_usize;
    for hold in [1_usize, 3] {
        // The last new sample of the ramp.
        let last = ((ramp_ticks - 1) / hold) * hold;
        let mut st = ctl.new_state();
        let mut new_samples = 0;
        let mut prev_load = [f64::NAN; 4];
        for k in 0..ramp_ticks + 2 * hold_max_ticks {
            let sample = ((k / hold) * hold).min(last);
            #[allow(clippy::cast_precision_loss)]
            let t = sample as f64 * DT;
            let mut input = BsmcInput::<3, 4>::default();
            for (l, r) in input.dynamic_tire_load_n.iter_mut().zip(slopes) {
                *l = r * t;
            }
            let out = ctl.step(&mut st, &input, DT);
            if k > 0 && input.dynamic_tire_load_n != prev_load {
                new_samples += 1;
            }
            prev_load = input.dynamic_tire_load_n;
            if new_samples == 0 {
                continue;
            }
            // The ramp's rate while the ramp lasts and its last sample is held; none after.
            let rate_on = if k < last + hold_max_ticks { 1.0 } else { 0.0 };
            for ((got, load), r) in out
                .tire_feedback_n
                .iter()
                .zip(input.dynamic_tire_load_n)
                .zip(slopes)
            {
                let want = -kp * load - kd * r * rate_on;
                assert_relative_eq!(*got, want, epsilon = 1e-6);
            }
        }
        assert!(new_samples >= 9, "hold {hold}: {new_samples} new samples");
    }
}

/// The tire-load rate term `−κd·dΔFz/dt` of each corner on every tick of a run of `ctl` fed
/// the dynamic tire load `load(k)` on tick `k` (everything else at rest).
fn rate_terms<const D: usize, const C: usize>(
    ctl: &Bsmc<D, C>,
    ticks: usize,
    load: impl Fn(usize) -> [f64; C],
) -> Vec<[f64; C]> {
    let kp = ctl.config().tire_load_feedback.unwrap().load_gain;
    let mut st = ctl.new_state();
    (0..ticks)
        .map(|k| {
            let input = BsmcInput::<D, C> {
                dynamic_tire_load_n: load(k),
                ..BsmcInput::default()
            };
            let out = ctl.step(&mut st, &input, DT);
            // The term is `−κp·ΔFz − κd·dΔFz/dt`: its rate part, with ΔFz the input.
            let mut term = out.tire_feedback_n;
            for (t, l) in term.iter_mut().zip(input.dynamic_tire_load_n) {
                *t += kp * l;
            }
            term
        })
        .collect()
}

/// A smooth load sampled every `period` ticks, stalled (its sensor stopped, the last value
/// repeated) from the sample at tick `stall` to tick `resume`, sampled again from there on
/// with a new phase of its sample grid; `resume == stall` gives the same load never stalled,
/// on the grid it has after the resume.
fn held_load<const C: usize>(
    signal: impl Fn(f64) -> [f64; C],
    period: usize,
    stall: usize,
    resume: usize,
) -> impl Fn(usize) -> [f64; C] {
    move |k| {
        let grid = |k: usize, phase: usize| {
            let k = i64::try_from(k).unwrap();
            let phase = i64::try_from(phase).unwrap();
            let p = i64::try_from(period).unwrap();
            usize::try_from(phase + (k - phase).div_euclid(p) * p).unwrap_or(0)
        };
        let sample = if stall == resume || k >= resume {
            grid(k, resume)
        } else if k >= stall {
            stall
        } else {
            grid(k, 0)
        };
        #[allow(clippy::cast_precision_loss)]
        signal(sample as f64 * DT)
    }
}

fn resumed_load_gives_no_rate_kick<const D: usize, const C: usize>(name: &str, ctl: &Bsmc<D, C>) {
    // A held-sample load (a smooth ΔFz refreshed every 5 ticks) whose sensor stops for four to
    // five times `sample_hold_max_s` and resumes with the smooth load's next sample, at every
    // phase of the resume against the hold time-outs (one of them a tick after a time-out).
    // Oracle: every rate the law forms is a difference quotient of the load's samples, or a
    // first-order filter's convex combination of such quotients and zero, so by the mean value
    // theorem its magnitude is at most the load's largest true rate `A·ω`; the term at most
    // `κd·A·ω` (margin 1e-9 relative, for rounding). After the resume the term must also come
    // back to that of the same load never stalled.
    let f = ctl.config().tire_load_feedback.unwrap();
    let hold_ticks = f.sample_hold_max_s / DT;
    let (period, stall) = (5_usize, 100_usize);
    // 5 Hz: over a stall of 80–98 ms the load moves by up to 2·A·sin(ω·T/2) ≈ 2·A.
    let amp = [2500.0, 2000.0, 1500.0, 1000.0];
    let omega = 2.0 * std::f64::consts::PI * 5.0;
    let signal = |t: f64| {
        let mut l = [0.0; C];
        for (c, v) in l.iter_mut().enumerate() {
            #[allow(clippy::cast_precision_loss)]
            let phase = 0.7 * c as f64;
            *v = amp[c] * (omega * t + phase).sin();
        }
        l
    };
    let bound: Vec<f64> = (0..C)
        .map(|c| f.load_rate_gain_s * amp[c] * omega * (1.0 + 1e-9))
        .collect();
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let first_resume = stall + (4.0 * hold_ticks).round() as usize;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let resume_phases = hold_ticks.round() as usize;
    let settle = 10 * period;
    // Largest term over `bound` on any tick, and on the ticks from the resume on (N as well).
    let (mut worst, mut worst_resumed, mut worst_n) = (0.0_f64, 0.0_f64, 0.0_f64);
    for resume in first_resume..first_resume + resume_phases {
        let ticks = resume + 2 * settle;
        let got = rate_terms(ctl, ticks, held_load(signal, period, stall, resume));
        let never_stalled = rate_terms(ctl, ticks, held_load(signal, period, resume, resume));
        for (k, (g, n)) in got.iter().zip(&never_stalled).enumerate() {
            for c in 0..C {
                worst = worst.max(g[c].abs() / bound[c]);
                if k >= resume {
                    worst_resumed = worst_resumed.max(g[c].abs() / bound[c]);
                    worst_n = worst_n.max(g[c].abs());
                }
                if k >= resume + settle {
                    assert!(
                        (g[c] - n[c]).abs() < 1e-3 * bound[c],
                        "{name}: resume at tick {resume}, tick {k}, corner {c}: {} N, never \
                         stalled {} N",
                        g[c],
                        n[c]
                    );
                }
            }
        }
        // The feedback is active: before the stall the term reaches most of its bound.
        let before = (0..C)
            .map(|c| {
                got[..stall]
                    .iter()
                    .map(|g| g[c].abs() / bound[c])
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(
            before > 0.8,
            "{name}: rate term before the stall {before:.3}·κd·A·ω"
        );
    }
    println!(
        "{name}: largest |κd·dΔFz/dt| term {worst:.3}·κd·A·ω over the resume phases, \
         {worst_resumed:.3}·κd·A·ω from the resume on (largest {worst_n:.0} N; κd·A·ω {:.0} N \
         on the largest corner)",
        bound[0]
    );
    assert!(
        worst <= 1.0,
        "{name}: rate term {worst:.3}·κd·A·ω after a stalled load resumed"
    );
}

#[test]
fn a_stalled_tire_load_that_resumes_gives_no_rate_kick() {
    // Seed 001's full car with its configuration's tire-load feedback, and the quarter car
    // with the same feedback added.
    let full = common::seed001_full();
    resumed_load_gives_no_rate_kick("full car", &FullBsmc::full(full_config(), &full).unwrap());
    let quarter = common::seed001_quarter();
    let cfg = BsmcConfig {
        tire_load_feedback: full_config().tire_load_feedback,
        ..quarter_config()
    };
    resumed_load_gives_no_rate_kick("quarter car", &QuarterBsmc::quarter(cfg, &quarter).unwrap());
}

#[test]
fn a_fresh_flag_gives_the_exact_rate_when_a_load_at_rest_starts_to_move() {
    // The full car's load, sampled every 5 ticks (10 ms), stays exactly 0 for 0.2 s (a car at
    // rest), then ramps at R. With the caller's fresh flag the first change is taken over the
    // 10 ms since the previous sample: term κd·(1 − a)·R, a = e^(−10 ms / filter). Without it
    // the repeated zeros cannot be told from a stall, and the change is spread over the 0.2 s.
    let ctl = FullBsmc::full(full_config(), &common::seed001_full()).unwrap();
    let f = ctl.config().tire_load_feedback.unwrap();
    let (period, start, ramp) = (5_usize, 100_usize, 50_000.0);
    let sample_s = period as f64 * DT;
    #[allow(clippy::cast_precision_loss)]
    let load = |k: usize| {
        let held = k - k % period;
        if held <= start {
            0.0
        } else {
            ramp * (held - start) as f64 * DT
        }
    };
    let first_change = start + period;
    let run = |flag: bool| {
        let mut st = ctl.new_state();
        let mut term = 0.0;
        for k in 0..=first_change {
            let l = load(k);
            let input = BsmcInput::<3, 4> {
                dynamic_tire_load_n: [l; 4],
                tire_load_fresh: flag.then_some(k % period == 0),
                ..BsmcInput::default()
            };
            let out = ctl.step(&mut st, &input, DT);
            term = out.tire_feedback_n[0] + f.load_gain * l;
        }
        term
    };
    let a = (-sample_s / f.rate_filter_s).exp();
    let exact = -f.load_rate_gain_s * (1.0 - a) * ramp;
    let (flagged, inferred) = (run(true), run(false));
    println!("first change: flagged {flagged:.2} N, inferred {inferred:.2} N, exact {exact:.2} N");
    assert_relative_eq!(flagged, exact, max_relative = 1e-9);
    assert!(inferred.abs() < 0.2 * exact.abs(), "{inferred} vs {exact}");
}

#[test]
fn a_gap_of_invalid_input_gives_no_rate_kick_when_the_load_returns() {
    // The full car's load sensor returns NaN for 50 ms (invalid input: zero force), then the
    // smooth load again. Across the gap the law saw no time pass, so without a restart the
    // load's change over the gap would be divided by the time before it. Oracle as for the
    // stalled load: at most κd·A·ω.
    let ctl = FullBsmc::full(full_config(), &common::seed001_full()).unwrap();
    let f = ctl.config().tire_load_feedback.unwrap();
    let (amp, omega) = (2500.0, 2.0 * std::f64::consts::PI * 5.0);
    let bound = f.load_rate_gain_s * amp * omega * (1.0 + 1e-9);
    // From a zero of the sine to its crest: the load moves by A across the 50 ms gap.
    let (gap_from, gap_to) = (100, 125);
    #[allow(clippy::cast_precision_loss)]
    let load = |k: usize| {
        if (gap_from..gap_to).contains(&k) {
            [f64::NAN; 4]
        } else {
            [amp * (omega * (k - k % 5) as f64 * DT).sin(); 4]
        }
    };
    let terms = rate_terms(&ctl, 300, load);
    let worst = terms[gap_to..]
        .iter()
        .map(|t| t[0].abs() / bound)
        .fold(0.0_f64, f64::max);
    let before = terms[..gap_from]
        .iter()
        .map(|t| t[0].abs() / bound)
        .fold(0.0_f64, f64::max);
    println!("rate term after the gap {worst:.3}·κd·A·ω (before it {before:.3})");
    assert!(before > 0.5, "the feedback is active: {before:.3}");
    assert!(worst <= 1.0, "rate term {worst:.3}·κd·A·ω after the gap");
}

/// `ṡ` measured on the plant: one tick of the law at state `x`, the plant integrated over a
/// short `h` with that force, the law evaluated again at the new state and time; compared with
/// `−c2·s − η·sat(s/φ)` for every coordinate.
fn check_sliding_dynamics<const D: usize, const C: usize, M: Model<N> + Clone, const N: usize>(
    ctl: &Bsmc<D, C>,
    model: &M,
    x: SVector<f64, N>,
    input_of: impl Fn(&Outputs) -> BsmcInput<D, C>,
    plan_from: ([f64; D], [f64; D]),
    tau: f64,
) -> [f64; D] {
    let h = 1e-6;
    let mut st = ctl.new_state();
    ctl.replan(&mut st, &plan_from.0, &plan_from.1);
    // Advance the reference clock to `tau` with invalid-free zero-force ticks of length tau.
    let _ = ctl.step(&mut st, &BsmcInput::default(), tau);
    let o0 = model.outputs(0.0, &x, &Input::default());
    let mut st1 = st;
    let out0 = ctl.step(&mut st1, &input_of(&o0), h);
    assert!(!out0.saturated, "pick a state inside the force limit");
    let input = Input {
        force_n: out0.plant_forces_n(),
        ..Input::default()
    };
    let mut sim = Stepper::new(model.clone(), x, h / 4.0);
    sim.advance(&input, h);
    let o1 = model.outputs(h, sim.state(), &input);
    let out1 = ctl.step(&mut st1, &input_of(&o1), h);
    let mut rel = [0.0; D];
    let gains = [
        ctl.config().heave,
        ctl.config().pitch.unwrap_or(ctl.config().heave),
        ctl.config().roll.unwrap_or(ctl.config().heave),
    ];
    for k in 0..D {
        let s = out0.axes[k].s;
        let g = gains[k];
        let want = -g.c2 * s - g.eta * (s / g.phi).clamp(-1.0, 1.0);
        let got = (out1.axes[k].s - s) / h;
        rel[k] = (got - want).abs() / want.abs();
        println!(
            "axis {k}: s {s:.5}, |s|/φ {:.3}, ṡ measured {got:.6}, law {want:.6}",
            s.abs() / g.phi
        );
    }
    rel
}

#[test]
fn sliding_variable_obeys_the_reaching_law_on_the_plant_dynamics() {
    // Quarter car: one state inside the boundary layer, one outside.
    let params = common::seed001_quarter();
    let ctl = QuarterBsmc::quarter(quarter_config(), &params).unwrap();
    let car = NonlinearQuarterCar::new(&params).unwrap();
    for x in [
        // [zs, zu, żs, żu]: extending (ḋ > 0), compressing (ḋ < 0), large travel (cubic term).
        SVector::<f64, 4>::new(0.02, 0.01, 0.03, -0.1),
        SVector::<f64, 4>::new(0.03, 0.02, -0.05, 0.3),
        SVector::<f64, 4>::new(0.12, -0.05, 0.2, 0.1),
    ] {
        let rel = check_sliding_dynamics(&ctl, &car, x, BsmcInput::quarter, ([0.05], [0.1]), 0.3);
        assert!(rel[0] < 1e-3, "{rel:?}");
    }
    // Half car: heave and pitch.
    let params = common::seed001_half();
    let ctl = HalfBsmc::half(half_config(), &params).unwrap();
    let car = HalfCar::new(&params).unwrap();
    let mut x = SVector::<f64, 8>::zeros();
    x.copy_from_slice(&[0.01, 0.005, -0.01, 0.02, 0.05, -0.02, 0.2, -0.1]);
    let rel = check_sliding_dynamics(
        &ctl,
        &car,
        x,
        BsmcInput::half,
        ([0.02, 0.004], [0.0, 0.05]),
        0.2,
    );
    assert!(rel.iter().all(|r| *r < 1e-3), "{rel:?}");
    // Full car without tire-load feedback (which is not part of the body law): heave,
    // pitch, roll through the pseudo-inverse allocation.
    let params = common::seed001_full();
    let cfg = BsmcConfig {
        tire_load_feedback: None,
        ..full_config()
    };
    let ctl = FullBsmc::full(cfg, &params).unwrap();
    let car = FullCar::new(&params).unwrap();
    let x = SVector::<f64, 14>::from_fn(|i, _| 0.004 * ((i as f64) * 1.3).sin());
    let rel = check_sliding_dynamics(
        &ctl,
        &car,
        x,
        BsmcInput::full,
        ([0.01, -0.003, 0.002], [0.02, 0.01, -0.01]),
        0.1,
    );
    assert!(rel.iter().all(|r| *r < 1e-3), "{rel:?}");
}

#[test]
fn pseudo_inverse_allocation_is_exact_and_minimal() {
    let params = common::seed001_full();
    let ctl = FullBsmc::full(full_config(), &params).unwrap();
    let b = &params.body;
    let t = [
        [1.0, 1.0, 1.0, 1.0],
        [
            -b.cg_to_front_m,
            -b.cg_to_front_m,
            b.cg_to_rear_m,
            b.cg_to_rear_m,
        ],
        [b.roll_arm_m, -b.roll_arm_m, b.roll_arm_m, -b.roll_arm_m],
    ];
    let alloc = ctl.allocation();
    // T·T⁺ = I.
    for (i, row) in t.iter().enumerate() {
        for j in 0..3 {
            let v: f64 = row.iter().zip(alloc).map(|(t, a)| t * a[j]).sum();
            assert_relative_eq!(v, f64::from(u8::from(i == j)), epsilon = 1e-12);
        }
    }
    // Minimal: the allocated forces have no component along the warp null space [1, −1, −1, 1].
    let warp = [1.0, -1.0, -1.0, 1.0];
    for j in 0..3 {
        let w: f64 = warp.iter().zip(alloc).map(|(n, a)| n * a[j]).sum();
        assert!(w.abs() < 1e-12);
    }
}

#[test]
fn reference_brings_a_displaced_body_to_rest_in_the_reference_time() {
    // Quintic boundary conditions.
    let r = QuinticReference::new(0.05, -0.2, 1.0);
    let (q0, v0, a0) = r.eval(0.0);
    assert_relative_eq!(q0, 0.05, epsilon = 1e-15);
    assert_relative_eq!(v0, -0.2, epsilon = 1e-15);
    assert_eq!(a0, 0.0);
    let (q1, v1, a1) = r.eval(1.0 - 1e-12);
    assert!(q1.abs() < 1e-12 && v1.abs() < 1e-10 && a1.abs() < 1e-9);
    assert_eq!(r.eval(1.5), (0.0, 0.0, 0.0));
    // Rates are the derivatives of the position (central differences).
    for tau in [0.1, 0.45, 0.8] {
        let h = 1e-6;
        let (qp, vp, _) = r.eval(tau + h);
        let (qm, vm, _) = r.eval(tau - h);
        let (_, v, a) = r.eval(tau);
        assert_relative_eq!((qp - qm) / (2.0 * h), v, max_relative = 1e-7);
        assert_relative_eq!((vp - vm) / (2.0 * h), a, max_relative = 1e-6);
    }

    // Closed loop: the quarter car released with the body 5 cm up follows the reference and is
    // at rest after the reference time.
    let params = common::seed001_quarter();
    let ctl = QuarterBsmc::quarter(quarter_config(), &params).unwrap();
    let car = NonlinearQuarterCar::new(&params).unwrap();
    let x0 = SVector::<f64, 4>::new(0.05, 0.0, 0.0, 0.0);
    let mut sim = Stepper::new(car, x0, PLANT_STEP_S);
    let mut st = ctl.new_state();
    let mut input = Input::default();
    let mut worst_e1: f64 = 0.0;
    let t_ref = ctl.config().reference_time_s;
    let ticks = ((t_ref + 0.5) / DT).round() as usize;
    let mut first = None;
    for k in 0..ticks {
        let o = car.outputs(sim.time(), sim.state(), &input);
        let out = ctl.step(&mut st, &BsmcInput::quarter(&o), DT);
        if k == 0 {
            first = Some(out);
        }
        worst_e1 = worst_e1.max(out.axes[0].e1.abs());
        assert!(!out.saturated);
        input.force_n = out.plant_forces_n();
        sim.advance(&input, DT);
    }
    let first = first.unwrap();
    // Bumpless take-over: no tracking error on the first tick, the force only holds the
    // displaced spring.
    assert_eq!(first.axes[0].e1, 0.0);
    assert_eq!(first.axes[0].s, 0.0);
    assert_relative_eq!(first.force_n[0], first.cancellation_n[0], epsilon = 1e-9);
    let zs = sim.state()[0];
    let vzs = sim.state()[2];
    println!(
        "released 5 cm up: largest |e1| {worst_e1:.2e} m; after {:.1} s zs {zs:.2e} m, żs {vzs:.2e} m/s",
        t_ref + 0.5
    );
    assert!(worst_e1 < 1e-3);
    assert!(zs.abs() < 1e-3 && vzs.abs() < 1e-3);
}

#[test]
fn invalid_input_gives_zero_force_and_reset_replans() {
    let params = common::seed001_quarter();
    let ctl = QuarterBsmc::quarter(quarter_config(), &params).unwrap();
    let mut st = ctl.new_state();
    let mut bad = BsmcInput::<1, 1>::default();
    bad.rate[0] = f64::NAN;
    let out = ctl.step(&mut st, &bad, DT);
    assert!(out.invalid_input);
    assert_eq!(out.force_n, [0.0]);
    assert!(!st.planned());
    let mut good = BsmcInput::<1, 1>::default();
    good.position[0] = 0.02;
    let _ = ctl.step(&mut st, &good, DT);
    assert!(st.planned());
    assert_relative_eq!(st.reference_clock_s(), DT);
    ctl.reset(&mut st);
    assert!(!st.planned());
    assert_eq!(st.reference_clock_s(), 0.0);
}

#[test]
fn validation_names_the_parameter() {
    type E = BsmcConfigError;
    let q = common::seed001_quarter();
    let h = common::seed001_half();
    let f = common::seed001_full();
    let mut c = quarter_config();
    c.heave.c1 = 0.0;
    assert_eq!(
        QuarterBsmc::quarter(c, &q).unwrap_err(),
        E::C1(BsmcAxis::Heave)
    );
    let mut c = half_config();
    c.pitch.as_mut().unwrap().phi = -1.0;
    assert_eq!(HalfBsmc::half(c, &h).unwrap_err(), E::Phi(BsmcAxis::Pitch));
    let mut c = full_config();
    c.roll.as_mut().unwrap().c2 = f64::NAN;
    assert_eq!(FullBsmc::full(c, &f).unwrap_err(), E::C2(BsmcAxis::Roll));
    let mut c = full_config();
    c.heave.eta = -1.0;
    assert_eq!(FullBsmc::full(c, &f).unwrap_err(), E::Eta(BsmcAxis::Heave));
    // Laws a car lacks or needs.
    assert_eq!(
        QuarterBsmc::quarter(half_config(), &q).unwrap_err(),
        E::Unused(BsmcAxis::Pitch)
    );
    assert_eq!(
        FullBsmc::full(half_config(), &f).unwrap_err(),
        E::Missing(BsmcAxis::Roll)
    );
    let mut c = quarter_config();
    c.reference_time_s = 0.0;
    assert_eq!(QuarterBsmc::quarter(c, &q).unwrap_err(), E::ReferenceTime);
    let mut c = full_config();
    c.tire_load_feedback.as_mut().unwrap().load_gain = -1.0;
    assert_eq!(FullBsmc::full(c, &f).unwrap_err(), E::TireLoadGain);
    let mut c = full_config();
    c.tire_load_feedback.as_mut().unwrap().sample_hold_max_s = f64::INFINITY;
    assert_eq!(FullBsmc::full(c, &f).unwrap_err(), E::TireSampleHold);
    // Vehicle errors pass through.
    let mut bad = q.clone();
    bad.limits.actuator_force_n = 0.0;
    assert!(matches!(
        QuarterBsmc::quarter(quarter_config(), &bad).unwrap_err(),
        E::Vehicle(_)
    ));
    assert!(E::Phi(BsmcAxis::Pitch).to_string().contains("pitch.phi"));
}
