//! Seed 000's NN-predictive air-suspension controller in the loop: the recording → training
//! pipeline, the law on the seed's bump (measured against the passive cars), and its
//! configuration checks.

use std::path::{Path, PathBuf};

use plant::scenario::{ControlLaw, Passive, Runner, Scenario, SensorFrames, run};
use report::nn::{NnAirLaw, Recording, load_controller_file, record, train};

fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).to_path_buf()
}

fn bump() -> Scenario {
    Scenario::load(root().join("configs/scenarios/seed000_bump.toml")).unwrap()
}

fn nnpc_config() -> PathBuf {
    root().join("configs/controllers/nnpc_seed000.toml")
}

/// 28 s of excitation (four bump episodes), trained one-step-ahead. Threshold: the network
/// must predict the held-out block at most half as badly as persistence (`ŷ(k+1) = y(k)`),
/// the trivial predictor that a 10 ms deflection signal already makes hard to beat; on the
/// 80 s recording it does ≈ 50× better one-step, so 2× leaves room for the short record and
/// the few epochs here while still failing a network that learnt nothing. On this short
/// record the seed's 9-neuron network overfits (one corner only matched persistence), so the
/// test trains 3 neurons with the seed's 7 + 7 delays.
#[test]
fn a_short_recording_trains_a_network_that_beats_persistence() {
    let sc = bump();
    let mut cfg = load_controller_file(&nnpc_config()).unwrap();
    let rec = record(&sc, &cfg, 28.0, 3).unwrap();
    assert_eq!(rec.rows.len(), 2800);
    assert_eq!(rec.rows.last().unwrap().episode, 3);
    // The CSV round trip is exact (Rust prints the shortest round-tripping float).
    let back = Recording::from_csv(&rec.to_csv()).unwrap();
    assert_eq!(back, rec);
    // The excitation spans the command range and moves the corners both ways.
    for c in 0..4 {
        let (lo, hi) = rec.rows.iter().fold((f64::MAX, f64::MIN), |(l, h), r| {
            (l.min(r.u[c]), h.max(r.u[c]))
        });
        assert!(lo < -0.5 && hi > 0.5, "corner {c}: u in [{lo}, {hi}]");
    }
    // A 3-neuron network (50 weights): the seed's 9 neurons (154 weights) overfit 28 s.
    cfg.training.hidden = 3;
    cfg.training.max_epochs = 30;
    cfg.training.prediction_steps = 1;
    cfg.training.restarts = 1;
    let w = train(&rec, &cfg.training).unwrap();
    for c in &w.corners {
        println!(
            "{}: training {:.2e} validation {:.2e} persistence {:.2e} ({} epochs, {:?})",
            c.corner,
            c.training_nmse,
            c.validation_nmse,
            c.persistence_validation_nmse,
            c.epochs,
            c.stop
        );
        assert!(
            c.validation_nmse < 0.5 * c.persistence_validation_nmse,
            "{}: {} vs persistence {}",
            c.corner,
            c.validation_nmse,
            c.persistence_validation_nmse
        );
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Seed 000 claims that the NN-predictive air suspension lowers the body, pitch and roll
/// accelerations and the suspension working space over the bump. Measured here with the
/// committed network and the seed's Table 1a settings (heave peak / RMS in m/s², travel
/// peak per corner in m):
/// - conventional passive (65 kN/m, 11 085 N·s/m): 0.851 / 0.203, travel ≤ 0.011;
/// - air springs, valves closed: 0.915 / 0.240, travel ≤ 0.024;
/// - air springs with the NNPC: 1.183 / 0.308, travel FL FR RL RR 0.034 0.044 0.015 0.007
///   (the rear right below the closed-valve 0.011, the fronts twice as high).
///
/// The claim is not reproduced: regulating the deflection with an integrating valve stiffens
/// the corner at the bump's ≈1 Hz, so the body follows the road more, and the model's
/// 90-step predictions (validation NMSE 0.09–0.21) are not good enough to win back what the
/// valve's air-mass changes cost. This test pins the measured direction so a change is
/// noticed, and that the law stays bounded and keeps the corners within the stroke.
#[test]
fn on_the_seed_bump_the_nnpc_acts_but_does_not_lower_body_acceleration() {
    let sc = bump();
    let mut conv = sc.clone();
    conv.file.conventional_springs = true;
    let passive = run(&conv, &mut Passive).unwrap().metrics;
    let closed = run(&sc, &mut Passive).unwrap().metrics;

    let mut law = NnAirLaw::from_config(&nnpc_config(), &sc).unwrap();
    let mut runner = Runner::new(&sc, law.is_passive()).unwrap();
    let mut frames = SensorFrames::default();
    let (mut active, mut samples, mut iterations) = (0usize, 0usize, 0u64);
    while !runner.done() {
        runner.sense(&mut frames);
        let cmd = law.step(runner.time(), &frames, runner.dt());
        assert!(cmd.valve.iter().all(|u| (-1.0..=1.0).contains(u)));
        assert_eq!(cmd.force_n, [0.0; 4]);
        assert_eq!(cmd.abs_pressure_kpa, [0.0; 4]);
        if runner.tick().is_multiple_of(5) {
            samples += 1;
            active += usize::from(cmd.valve.iter().any(|u| u.abs() > 0.05));
            iterations += law
                .last_outputs()
                .iter()
                .map(|o| u64::from(o.iterations))
                .sum::<u64>();
            assert_eq!(law.predicted_track(0).len(), 90);
        }
        runner.apply(&cmd);
        runner.advance();
    }
    let nn = runner.finish(law.name()).unwrap();
    let m = &nn.metrics;
    let pitch = rms(&nn.log.column(3));
    println!(
        "heave peak/RMS: passive {:.3}/{:.3}, valves closed {:.3}/{:.3}, NNPC {:.3}/{:.3}; \
         NNPC pitch-rate RMS {pitch:.4}; active {active}/{samples} samples, {:.1} iterations per corner-sample",
        passive.ride.peak_accel_mps2,
        passive.ride.rms_accel_mps2,
        closed.ride.peak_accel_mps2,
        closed.ride.rms_accel_mps2,
        m.ride.peak_accel_mps2,
        m.ride.rms_accel_mps2,
        iterations as f64 / (4 * samples) as f64
    );
    // The law works the valves on most samples and iterates.
    assert!(active * 2 > samples);
    assert!(iterations > 0);
    // Measured direction: body acceleration higher than with the valves closed.
    assert!(m.ride.rms_accel_mps2 > closed.ride.rms_accel_mps2);
    assert!(m.ride.peak_accel_mps2 > closed.ride.peak_accel_mps2);
    // The air car with closed valves is itself livelier than the seed's stiff, heavily damped
    // conventional baseline on this bump.
    assert!(closed.ride.rms_accel_mps2 > passive.ride.rms_accel_mps2);
    // Bounded: the corners stay well inside the ±0.4 m sensor range (and the stroke).
    for c in &m.corners {
        assert!(c.travel_peak_m < 0.1, "travel {}", c.travel_peak_m);
    }
}

#[test]
fn the_law_names_what_is_wrong() {
    let sc = bump();
    let mut conv = sc.clone();
    conv.file.conventional_springs = true;
    let e = NnAirLaw::from_config(&nnpc_config(), &conv).unwrap_err();
    assert!(e.to_string().contains("air springs"), "{e}");
    let mut slow = sc.clone();
    slow.file.loop_rate_hz = 350.0; // 3.5 loop periods per 10 ms sample
    let e = NnAirLaw::from_config(&nnpc_config(), &slow).unwrap_err();
    assert!(e.to_string().contains("sample_period_s"), "{e}");
    let e = NnAirLaw::from_config(Path::new("no/such/file.toml"), &sc).unwrap_err();
    assert!(e.to_string().contains("no/such/file.toml"), "{e}");
}
