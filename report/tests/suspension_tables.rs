//! The suspension seed tables (seeds 001–004) on our models: each table's ranking is
//! reproduced with every constraint satisfied, or the table says why not in a note.

use std::path::PathBuf;

use report::suspension::tables::{self, Cell, Configs, SeedTable};

fn configs() -> Configs {
    Configs::new(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."))
}

fn show(t: &SeedTable) {
    println!("{t:?}");
}

/// The shape every renderer relies on: one cell per column in both figure sets.
fn check_shape(t: &SeedTable) {
    assert!(!t.title.is_empty() && !t.source.is_empty());
    assert!(!t.rows.is_empty());
    for r in &t.rows {
        assert_eq!(r.ours.len(), t.columns.len(), "{}", r.label);
        assert_eq!(r.seed.len(), t.columns.len(), "{}", r.label);
    }
}

/// A ranking not reproduced must be explained by a note naming what differs.
fn check_ranking_or_note(t: &SeedTable) {
    if !t.ranking_reproduced {
        assert!(
            t.notes.iter().any(|n| n.contains("not")),
            "{}: ranking not reproduced and no note says so",
            t.title
        );
    }
}

fn num(c: &Cell) -> f64 {
    match c {
        Cell::Num(x) => *x,
        other => panic!("not a number: {other:?}"),
    }
}
#[test]
fn seed001_bsmc_pid_passive_on_three_cars() {
    let t = tables::seed001(&configs()).unwrap();
    show(&t);
    check_shape(&t);
    check_ranking_or_note(&t);
    // Quarter, half, and the full car at the seed's 20 m/s and at 10 m/s.
    assert_eq!(t.rows.len(), 12);
    let cars = ["quarter", "half", "full (20 m/s)", "full (10 m/s)"];
    let row = |car: &str, law: &str| {
        t.rows
            .iter()
            .find(|r| r.label == format!("{car} / {law}"))
            .unwrap_or_else(|| panic!("no row {car} / {law}"))
    };
    // Every car: BSMC beats PID beats passive on peak displacement and acceleration
    // (measured), and the table says the ranking is reproduced.
    for car in cars {
        let (b, p, q) = (row(car, "bsmc"), row(car, "pid"), row(car, "passive"));
        for k in 0..2 {
            assert!(num(&b.ours[k]) < num(&p.ours[k]), "{car} column {k}");
            assert!(num(&p.ours[k]) < num(&q.ours[k]), "{car} column {k}");
        }
        // BSMC keeps all three constraints on every car, the full car's wheels on the road
        // at 20 m/s included.
        assert_eq!(b.ours[5], Cell::Flag(true), "{}", b.label);
        assert!(num(&b.ours[2]) <= 1.0 + 1e-9 && num(&b.ours[3]) <= 1.0);
        assert!(num(&b.ours[4]) < 1.0, "{}", b.label);
    }
    assert!(t.ranking_reproduced);
    // PID and passive too, except on the full car at 20 m/s.
    for car in ["quarter", "half", "full (10 m/s)"] {
        for law in ["pid", "passive"] {
            assert_eq!(row(car, law).ours[5], Cell::Flag(true), "{car} / {law}");
        }
    }
    // There the bump's crest is above g: a run that breaks the tire-load limit is named in
    // the note on the wheels leaving the road, with the crest acceleration.
    let lift = t
        .notes
        .iter()
        .find(|n| n.starts_with("full (20 m/s) car: the bump's crest acceleration"));
    for law in ["pid", "passive"] {
        if num(&row("full (20 m/s)", law).ours[4]) >= 1.0 {
            let n = lift.expect("a note on the wheels leaving the road at 20 m/s");
            assert!(n.contains("wheels leave the road") && n.contains(&format!("{law} ")));
        }
    }
    assert!(t.notes.iter().any(|n| {
        n.starts_with("full (10 m/s) car: the bump's crest acceleration")
            && n.contains("every wheel stays on the road")
    }));
    // A violated constraint or a lost ranking is always written down.
    if !t.constraints_satisfied {
        assert!(t.notes.iter().any(|n| n.contains("constraint violated")));
    }
    for r in &t.rows {
        if r.ours[5] == Cell::Flag(false) {
            assert!(
                t.notes
                    .iter()
                    .any(|n| n.contains(&r.label.replace(" / ", " car, ")))
            );
        }
    }
}

/// A copy of the repository's `configs/` under the test's temporary directory, `edit`ed.
fn edited_configs(name: &str, edit: impl FnOnce(&std::path::Path)) -> Configs {
    fn copy(from: &std::path::Path, to: &std::path::Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            let dest = to.join(e.file_name());
            if e.file_type().unwrap().is_dir() {
                copy(&e.path(), &dest);
            } else {
                std::fs::copy(e.path(), dest).unwrap();
            }
        }
    }
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&root);
    copy(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs"),
        &root.join("configs"),
    );
    edit(&root.join("configs"));
    Configs::new(&root)
}

#[test]
fn seed002_refuses_a_pid_force_bound_that_differs_from_the_mpcs() {
    let c = edited_configs("seed002-bounds", |dir| {
        let f = dir.join("controllers/pid_seed002_loop.toml");
        let text = std::fs::read_to_string(&f).unwrap();
        assert!(text.contains("force_limit_n = 3000.0"));
        std::fs::write(
            &f,
            text.replace("force_limit_n = 3000.0", "force_limit_n = 2500.0"),
        )
        .unwrap();
    });
    let err = tables::seed002(&c).unwrap_err().to_string();
    for needle in [
        "pid_seed002_loop.toml",
        "loop.force_limit_n = Some(2500.0)",
        "u_max = 3000 N",
    ] {
        assert!(err.contains(needle), "lacks {needle:?}: {err}");
    }
    // An asymmetric MPC bound cannot be one limit: refused, naming the keys.
    let c = edited_configs("seed002-asymmetric", |dir| {
        let f = dir.join("controllers/mpc_seed002_table1.toml");
        let text = std::fs::read_to_string(&f).unwrap();
        std::fs::write(&f, text.replace("z_min = [-0.12]", "z_min = [-0.10]")).unwrap();
    });
    let err = tables::seed002(&c).unwrap_err().to_string();
    assert!(
        err.contains("mpc_seed002_table1.toml") && err.contains("z_min/z_max"),
        "{err}"
    );
}

#[test]
fn seed002_table1_passive_pid_mpc() {
    let t = tables::seed002(&configs()).unwrap();
    show(&t);
    check_shape(&t);
    check_ranking_or_note(&t);
    assert_eq!(t.rows.len(), 9);
    // Every ranking pair that fails is named in a note with its road.
    for road in ["sine", "step", "random"] {
        let row = |law: &str| {
            t.rows
                .iter()
                .find(|r| r.label == format!("{road} / {law}"))
                .unwrap()
        };
        for (better, worse) in [("mpc", "pid"), ("pid", "passive")] {
            let (b, w) = (row(better), row(worse));
            let holds = num(&b.ours[0]) < num(&w.ours[0]) && num(&b.ours[1]) < num(&w.ours[1]);
            if !holds {
                let tag = format!("{road}: {better} does not beat {worse}");
                assert!(
                    t.notes.iter().any(|n| n.starts_with(&tag)),
                    "missing note {tag}"
                );
            }
        }
    }
    // The seed's figures are carried unchanged from configs/published/seed002.toml.
    assert_eq!(t.rows[0].seed[0], Cell::Num(7.682));
    assert_eq!(t.rows[8].seed[1], Cell::Num(0.332));
    // The seed's ranking on our car: the seed's PID (acceleration error, ZN in the loop) and
    // the MPC each beat passive, and the MPC beats the PID, on both maximum and RMS body
    // acceleration on every road.
    let row = |label: String| t.rows.iter().find(|r| r.label == label).unwrap();
    let fig = |road: &str, law: &str, k: usize| num(&row(format!("{road} / {law}")).ours[k]);
    for road in ["sine", "step", "random"] {
        for law in ["pid", "mpc"] {
            for k in 0..2 {
                assert!(
                    fig(road, law, k) < fig(road, "passive", k),
                    "{road} / {law} column {k}"
                );
            }
            // The actuated laws keep their force and travel within the limits everywhere.
            let r = row(format!("{road} / {law}"));
            assert!(num(&r.ours[5]) > 0.0 && num(&r.ours[5]) <= 1.0 + 1e-9);
            assert!(num(&r.ours[6]) <= 1.0, "{road} / {law} travel");
        }
        for k in 0..2 {
            assert!(
                fig(road, "mpc", k) < fig(road, "pid", k),
                "{road} column {k}"
            );
        }
    }
    assert!(t.ranking_reproduced);
    // The step's note says where an MPC's first-tick peak would come from.
    assert!(
        t.notes
            .iter()
            .any(|n| n.starts_with("Step: the MPC's peak is"))
    );
    // On the sine and random roads every constraint holds for the actuated laws; on the ideal
    // step no law can keep the tire load below the static load: the tire deflects by the
    // whole 0.035 m before anything moves, kt·h / ((ms + mu)·g) of the car file.
    for label in [
        "sine / pid",
        "sine / mpc",
        "random / passive",
        "random / pid",
        "random / mpc",
    ] {
        assert_eq!(row(label.into()).ours[8], Cell::Flag(true), "{label}");
    }
    let bound = 190_000.0 * 0.035 / ((290.0 + 59.0) * 9.81);
    for law in ["passive", "pid", "mpc"] {
        let r = row(format!("step / {law}"));
        let tire = num(&r.ours[7]);
        assert!(tire >= bound - 1e-3 && tire < bound + 0.05, "{law}: {tire}");
        assert_eq!(r.ours[8], Cell::Flag(false));
    }
    assert!(!t.constraints_satisfied);
    // Every run whose constraints fail is named in a note.
    for r in &t.rows {
        if r.ours[8] == Cell::Flag(false) {
            let tag = format!("{}: constraint violated", r.label);
            assert!(t.notes.iter().any(|n| n.starts_with(&tag)), "{tag}");
        }
    }
}

#[test]
fn seed003_ziegler_nichols_and_table4() {
    let t = tables::seed003(&configs()).unwrap();
    show(&t);
    check_shape(&t);
    check_ranking_or_note(&t);
    let kcr = t
        .rows
        .iter()
        .find(|r| r.label.starts_with("Kcr, spool"))
        .unwrap();
    assert_eq!(kcr.seed[0], Cell::Num(4.915));
    assert_eq!(kcr.seed[1], Cell::Num(0.115));
    assert!(num(&kcr.ours[0]) > 0.0 && num(&kcr.ours[1]) > 0.0);
    // Seed Table 4's reductions, from the published figures: 78 %, 71 %, 60 %.
    let red: Vec<f64> = t.rows[..3].iter().map(|r| num(&r.seed[2])).collect();
    assert!((red[0] - 78.0).abs() < 0.5 && (red[1] - 71.0).abs() < 0.5);
    assert!((red[2] - 60.0).abs() < 0.5);
    // Table 4's ranking on our car: the ZN PID (tuned in the loop) lowers all three peaks
    // below passive, each measured on the run.
    for r in &t.rows[..3] {
        assert!(num(&r.ours[1]) < num(&r.ours[0]), "{}", r.label);
        assert!(num(&r.ours[2]) > 0.0, "{}", r.label);
    }
    assert!(t.ranking_reproduced);
    // Every constraint, passive and PID: force within A·Ps, travel within ±8 cm, tire load
    // below its static value.
    let ratio = |prefix: &str| {
        t.rows
            .iter()
            .find(|r| r.label.starts_with(prefix))
            .unwrap_or_else(|| panic!("no row {prefix}"))
    };
    for prefix in ["peak force", "peak travel", "peak dynamic"] {
        let r = ratio(prefix);
        for k in 0..2 {
            let x = num(&r.ours[k]);
            assert!((0.0..1.0).contains(&x), "{} column {k}: {x}", r.label);
        }
    }
    assert!(num(&ratio("peak force").ours[1]) > 0.0, "the PID acts");
    assert!(t.constraints_satisfied);
    // The force loop's critical point is the one the PID was tuned on.
    let force = ratio("Kcr, force loop");
    assert!(num(&force.ours[0]) > 0.0 && num(&force.ours[1]) > 0.0);
}

#[test]
fn seed004_step_response() {
    let t = tables::seed004(&configs()).unwrap();
    show(&t);
    check_shape(&t);
    check_ranking_or_note(&t);
    assert_eq!(t.rows.len(), 4);
    assert_eq!(t.rows[0].seed[0], Cell::Num(60.0));
    assert_eq!(t.rows[1].seed[0], Cell::Num(32.8));
    let figs = |i: usize| -> Vec<f64> { t.rows[i].ours.iter().map(num).collect() };
    let (passive, seed_loop) = (figs(0), figs(1));
    // The passive car overshoots its road step (a lightly damped body mode).
    assert!(passive[0] > 20.0);
    // The seed's loop on our model: lower overshoot, shorter settling and rise than passive,
    // and within the seed's requirements (overshoot ≤ 35 %, settling ≤ 2.3 s, rise ≤ 0.25 s).
    assert!(t.ranking_reproduced);
    assert!(seed_loop[0] < passive[0] && seed_loop[1] < passive[1] && seed_loop[2] < passive[2]);
    assert!(seed_loop[0] <= 35.0 && seed_loop[1] <= 2.3 && seed_loop[2] <= 0.25);
    // The same gains through the bus's force actuator are reported beside, with a note.
    assert!(t.rows[2].label.contains("force between body and wheel"));
    assert!(t.notes.iter().any(|n| n.contains("between body and wheel")));
    // Measured on the plant: the force within the command's range, the tire on the road.
    assert!(t.constraints_satisfied);
    assert!(
        t.notes
            .iter()
            .any(|n| n.starts_with("Constraints on the plant"))
    );
}

#[test]
#[ignore = "prints every table; run with --ignored --nocapture"]
fn print_tables() {
    for t in tables::all(&configs()).unwrap() {
        show(&t);
    }
}

#[test]
fn full_car_mpc_in_the_loop_keeps_force_and_travel_within_the_limits() {
    // Seed 002's method on seed 001's full car (configs/controllers/mpc_full_car_loop.toml) over
    // seed 001's bump, through the bus-side observer.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let s = plant::scenario::Scenario::load(root.join("configs/scenarios/seed001_full_bump.toml"))
        .unwrap();
    let cfg = root.join("configs/controllers/mpc_full_car_loop.toml");
    let mut law = report::suspension::build_law("mpc", Some(&cfg), &s).unwrap();
    let m = plant::scenario::run(&s, law.as_mut()).unwrap().metrics;
    let mut passive = report::suspension::build_law("passive", None, &s).unwrap();
    let p = plant::scenario::run(&s, passive.as_mut()).unwrap().metrics;
    let worst = |m: &plant::scenario::RunMetrics, f: fn(&plant::scenario::CornerMetrics) -> f64| {
        m.corners.iter().map(f).fold(0.0, f64::max)
    };
    println!(
        "full-car MPC on seed 001's bump: peak heave acceleration {:.3} m/s² (passive {:.3}), \
         peak travel {:.4} m (passive {:.4}), peak force {:.0} N, tire-load ratio {:.3} (passive {:.3})",
        m.ride.peak_accel_mps2,
        p.ride.peak_accel_mps2,
        worst(&m, |c| c.travel_peak_m),
        worst(&p, |c| c.travel_peak_m),
        worst(&m, |c| c.force_peak_n),
        worst(&m, |c| c.tire_load_ratio),
        worst(&p, |c| c.tire_load_ratio)
    );
    let c = m.constraints.unwrap();
    assert!(c.force_ok && c.travel_ok, "{c:?}");
    assert!(worst(&m, |c| c.force_peak_n) <= 5000.0 + 2.0);
}
