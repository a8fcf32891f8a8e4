//! Air-spring levelling through the daemon's own engine (the in-process closed loop that is
//! lockstep-identical to vecu over vcan) on the demo's run: bump, rough road, braking to a
//! stop. The levelling law of `configs/controllers/air_levelling.toml` must hold the ride
//! height while driving (not chase the road or ring), reach a raised target, and keep the
//! valves closed while the driver brakes, so the stop's pitch is not levelled away, until the
//! car has stood on the brake for the settling time.

use std::path::Path;

use chassisd::Config;
use chassisd::inproc::{self, Options};
use plant::scenario::Scenario;

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The demo's daemon configuration with its valves set to `valves`.
fn demo_with_valves(valves: &str) -> Config {
    let path = repo().join("configs/daemon/demo.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text.find("[air_valves]").unwrap();
    let end = start + text[start..].find("\n[").unwrap();
    let text = format!("{}[air_valves]\n{valves}\n{}", &text[..start], &text[end..]);
    // In process: no CAN interface is opened (as chassisd-sim).
    let mut t: toml::Table = toml::from_str(&text).unwrap();
    t["can"]
        .as_table_mut()
        .unwrap()
        .insert("check_interface".into(), toml::Value::Boolean(false));
    let text = toml::to_string(&t).unwrap();
    Config::from_toml(&text, &path).unwrap_or_else(|e| panic!("{e}"))
}

/// Mean deflection per corner (m) over `[from, to)` s, from vecu's truth log.
fn mean_deflection(truth_csv: &str, from: f64, to: f64) -> [f64; 4] {
    let mut lines = truth_csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let t = col("t_s");
    let d = ["fl", "fr", "rl", "rr"].map(|c| col(&format!("deflection_m_{c}")));
    let (mut sum, mut n) = ([0.0; 4], 0usize);
    for line in lines {
        let v: Vec<&str> = line.split(',').collect();
        let ts: f64 = v[t].parse().unwrap();
        if (from..to).contains(&ts) {
            for (s, &i) in sum.iter_mut().zip(&d) {
                *s += v[i].parse::<f64>().unwrap();
            }
            n += 1;
        }
    }
    assert!(n > 0, "no samples in [{from}, {to})");
    sum.map(|s| s / n as f64)
}

/// The configured levelling with the target ride height raised by `raise_m` at every corner.
fn levelling(raise_m: f64) -> Config {
    let mut c = demo_with_valves(
        "law = \"levelling\"\nparams_file = \"../controllers/air_levelling.toml\"",
    );
    let l = c.air_valves.levelling.as_mut().unwrap();
    for t in &mut l.target_height_m {
        *t += raise_m;
    }
    c
}

fn mm(d: [f64; 4]) -> [f64; 4] {
    d.map(|x| (x * 1e4).round() / 10.0)
}

#[test]
fn levelling_holds_the_ride_height_on_the_rough_road() {
    let scenario = Scenario::load(repo().join("configs/scenarios/demo_full_car.toml")).unwrap();
    let run = |c: &Config| inproc::run(c, &scenario, Options::default(), "levelling").unwrap();
    let closed = run(&demo_with_valves("law = \"closed\""));
    let level = run(&levelling(0.0));
    let raised = run(&levelling(0.015));
    let braking_s = scenario.file.braking.as_ref().unwrap().start_s;
    // While driving (bump, then the ISO 8608 road), 2 s windows: at the design height the
    // mean ride height of every corner stays within ±10 mm (a levelling loop that rings or
    // chases the road moves it by centimetres); raised by 15 mm, the car gets there within
    // 4 s, stays within the activation band of it and averages within ±5 mm.
    let mut from = 0.0;
    while from + 2.0 <= braking_s {
        let w = |r: &inproc::InprocRun| mean_deflection(&r.truth_csv, from, from + 2.0);
        let (c, l, r) = (w(&closed), w(&level), w(&raised));
        println!(
            "{from:4.1}–{:4.1} s: closed {:?}, levelling {:?}, raised 15 mm {:?} (mm)",
            from + 2.0,
            mm(c),
            mm(l),
            mm(r)
        );
        assert!(
            l.iter().all(|x| x.abs() < 0.010),
            "{from} s: {:?} mm",
            mm(l)
        );
        if from >= 4.0 {
            // An idle corner may sit up to the 8 mm activation band off before it acts.
            assert!(
                r.iter().all(|x| (x - 0.015).abs() < 0.008),
                "{from} s: {:?} mm",
                mm(r)
            );
        }
        from += 2.0;
    }
    let held = mean_deflection(&raised.truth_csv, 4.0, braking_s);
    println!("raised 15 mm, mean over 4 s – braking: {:?} mm", mm(held));
    assert!(
        held.iter().all(|x| (x - 0.015).abs() < 0.005),
        "{:?}",
        mm(held)
    );
    // Braking: levelling holds, so the valves stay closed from the pedal on (levelling the
    // stop's pitch away would leave the car off its height when the pitch releases): at rest
    // after the stop, brake still held, the design-height car is within ±5 mm and the raised
    // one within the activation band of its target.
    let end = scenario.file.duration_s;
    let (c, l, r) = (
        mean_deflection(&closed.truth_csv, end - 1.0, end),
        mean_deflection(&level.truth_csv, end - 1.0, end),
        mean_deflection(&raised.truth_csv, end - 1.0, end),
    );
    println!(
        "after the stop: closed {:?}, levelling {:?}, raised 15 mm {:?} (mm)",
        mm(c),
        mm(l),
        mm(r)
    );
    assert!(l.iter().all(|x| x.abs() < 0.005), "{:?} mm", mm(l));
    assert!(
        r.iter().all(|x| (x - 0.015).abs() < 0.008),
        "{:?} mm",
        mm(r)
    );
    // Closed from the pedal until the car has stood on the brake for the settling time
    // (standing on the brake, it may level again: loading at a standstill).
    let lv = levelling(0.0).air_valves.levelling.unwrap();
    for run in [&level, &raised] {
        let standstill_s = first_time(&run.truth_csv, braking_s, "vehicle_speed_mps", |v| {
            v.abs() <= lv.standstill_speed_mps
        });
        let hold_until = standstill_s.map_or(f64::INFINITY, |t| t + lv.standstill_settle_s - 0.05);
        let valve_braking = run
            .records
            .iter()
            .filter(|x| (braking_s + 0.05..hold_until).contains(&(x.planned_ns as f64 * 1e-9)))
            .map(|x| x.valve.iter().fold(0.0_f64, |m, v| m.max(v.abs())))
            .fold(0.0_f64, f64::max);
        println!("stood still at {standstill_s:?} s; valves closed until {hold_until:.2} s");
        assert_eq!(valve_braking, 0.0, "valves open while braking");
    }
}

/// The first time at or after `from` s in vecu's truth log at which column `name` satisfies
/// `pred`.
fn first_time(truth_csv: &str, from: f64, name: &str, pred: impl Fn(f64) -> bool) -> Option<f64> {
    let mut lines = truth_csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (t, c) = (col("t_s"), col(name));
    lines.find_map(|line| {
        let v: Vec<&str> = line.split(',').collect();
        let ts: f64 = v[t].parse().unwrap();
        (ts >= from && pred(v[c].parse().unwrap())).then_some(ts)
    })
}
