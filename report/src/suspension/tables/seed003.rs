//! Seed 003 Table 4: the Ziegler–Nichols-tuned PID on the hydraulic quarter car.

use super::*;

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed003Zn {
    kcr: f64,
    pcr_s: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed003Table4 {
    peak_accel_passive_mps2: f64,
    peak_accel_pid_mps2: f64,
    travel_passive_m: f64,
    travel_pid_m: f64,
    tire_deflection_passive_m: f64,
    tire_deflection_pid_m: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed003Limits {
    travel_m: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed003Published {
    source: String,
    ziegler_nichols: Seed003Zn,
    table4: Seed003Table4,
    limits: Seed003Limits,
}

/// Peak body acceleration and tire deflection of the car with its suspension locked (body and
/// wheel one mass `m` on the tire `kt`, no tire damping: `m·z̈ = −kt·(z − zr)`) over seed 003's
/// bump `zr = a·(1 − cos(ω·t))` (eq. 4), semi-implicit Euler at 10 µs for three bump periods.
fn rigid_peaks(m: f64, kt: f64, a: f64, f_hz: f64) -> (f64, f64) {
    let w = std::f64::consts::TAU * f_hz;
    let h = 1e-5;
    let (mut z, mut v, mut acc, mut defl) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (3.0 / (f_hz * h)) as usize;
    for k in 0..n {
        #[allow(clippy::cast_precision_loss)]
        let t = k as f64 * h;
        let zr = if t * f_hz < 1.0 {
            a * (1.0 - (w * t).cos())
        } else {
            0.0
        };
        let x = -kt * (z - zr) / m;
        acc = acc.max(x.abs());
        defl = defl.max((z - zr).abs());
        v += x * h;
        z += v * h;
    }
    (acc, defl)
}

fn reduction(passive: f64, pid: f64) -> f64 {
    100.0 * (1.0 - pid / passive)
}

/// Seed 003: the Ziegler–Nichols critical point (ours from `controllers::tuning` on seed
/// 003's spool loop, and on the force loop the bus gives) and Table 4 (peak sprung
/// acceleration, suspension travel and tire deflection, passive against the ZN-tuned PID,
/// with the reductions), on the 1 Hz bump; then the constraints of both runs as ratios: peak
/// actuator force over the actuator's `A·Ps`, peak travel over the seed's ±8 cm (Fig. 5a),
/// peak dynamic over static tire load (each must stay ≤ 1, the tire load below 1).
///
/// # Errors
/// Missing or invalid files, a failed search, or a run that fails.
pub fn seed003(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed003.toml");
    let pubd: Seed003Published = typed(read_table(&pp)?, &pp)?;
    let s = c.scenario("seed003_bump_1hz.toml")?;
    let VehicleParams::QuarterHydraulic(hp) = &s.vehicle else {
        return Err(Error::LawOnVehicle {
            law: "pid".into(),
            vehicle: s.vehicle.name().into(),
            why: "seed 003 needs the hydraulic quarter car",
        });
    };
    let spool = Seed003Loop::new(hp, Seed003LoopConfig::default())
        .and_then(|l| l.critical_point(&CriticalSearchConfig::default()))
        .map_err(|e| Error::Config {
            path: s.path.clone(),
            source: e.into(),
        })?;
    let loop_path = c.controller("pid_seed003_loop.toml");
    let force_cp = PidLoop::load(&loop_path)?.critical_point(&s)?;
    let passive = run_law(c, &s, "passive", None)?;
    let pid = run_law(c, &s, "pid", Some("pid_seed003_loop.toml"))?;
    let fig = |r: &RunResult| {
        (
            r.metrics.ride.peak_accel_mps2,
            max_corner(r, |k| k.travel_peak_m),
            max_corner(r, |k| k.tire_deflection_peak_m),
        )
    };
    let (pa, pt, pd) = fig(&passive);
    let (ca, ct, cd) = fig(&pid);
    let force_lim = hp.actuator.piston_area_m2 * hp.actuator.supply_pressure_pa;
    let travel_lim = pubd.limits.travel_m;
    let ratios = |r: &RunResult| {
        (
            max_corner(r, |k| k.force_peak_n) / force_lim,
            max_corner(r, |k| k.travel_peak_m) / travel_lim,
            max_corner(r, |k| k.tire_load_ratio),
        )
    };
    let (pf, ptr, pl) = ratios(&passive);
    let (cf, ctr, cl) = ratios(&pid);
    let ok = |f: f64, t: f64, l: f64| f <= 1.0 && t <= 1.0 && l < 1.0;
    let constraints_ok = ok(pf, ptr, pl) && ok(cf, ctr, cl);
    let t4 = pubd.table4;
    let row = |label: &str, p: f64, q: f64, sp: f64, sq: f64| Row {
        label: label.into(),
        ours: vec![p.into(), q.into(), reduction(p, q).into()],
        seed: vec![sp.into(), sq.into(), reduction(sp, sq).into()],
    };
    let mut rows = vec![
        row(
            "peak sprung acceleration (m/s²)",
            pa,
            ca,
            t4.peak_accel_passive_mps2,
            t4.peak_accel_pid_mps2,
        ),
        row(
            "peak suspension travel (m)",
            pt,
            ct,
            t4.travel_passive_m,
            t4.travel_pid_m,
        ),
        row(
            "peak tire deflection (m)",
            pd,
            cd,
            t4.tire_deflection_passive_m,
            t4.tire_deflection_pid_m,
        ),
    ];
    let ratio_row = |label: String, p: f64, q: f64| Row {
        label,
        ours: vec![p.into(), q.into(), Cell::None],
        seed: vec![Cell::None, Cell::None, Cell::None],
    };
    rows.push(ratio_row(
        format!("peak force / u_max (A·Ps = {force_lim:.0} N)"),
        pf,
        cf,
    ));
    rows.push(ratio_row(
        format!("peak travel / limit ({travel_lim} m)"),
        ptr,
        ctr,
    ));
    rows.push(ratio_row("peak dynamic / static tire load".into(), pl, cl));
    let zn = pubd.ziegler_nichols;
    rows.push(Row {
        label: "Kcr, spool loop (dimensionless) / Pcr (s)".into(),
        ours: vec![spool.kcr.into(), spool.pcr_s.into(), Cell::None],
        seed: vec![zn.kcr.into(), zn.pcr_s.into(), Cell::None],
    });
    if let Some(cp) = force_cp {
        rows.push(Row {
            label: "Kcr, force loop over the bus (N/m) / Pcr (s)".into(),
            ours: vec![cp.kcr.into(), cp.pcr_s.into(), Cell::None],
            seed: vec![Cell::None, Cell::None, Cell::None],
        });
    }
    let rigid = match s.road.profile {
        plant::road::Profile::CosineBumpTimed(b) => Some(rigid_peaks(
            hp.car.sprung_mass_kg + hp.car.unsprung_mass_kg,
            hp.car.tire_stiffness_n_per_m,
            b.amplitude_m,
            b.frequency_hz,
        )),
        _ => None,
    };
    let mut notes = vec![
        "Columns for the figure and constraint rows: passive, ZN-tuned PID, reduction (%). For the Kcr rows: Kcr, Pcr.".to_string(),
        "Our Kcr/Pcr on the spool loop come from controllers::tuning (travel measured, spool driven, 2 ms loop); seed 003's 4.915 / 0.115 s are the gain margin of its passive road-to-body response, a different loop (the tuning module reproduces that loop's margin separately). The bus carries force commands, so the PID in the loop measures the body displacement, the output seed 003 tunes on, and is tuned by the same procedure on that force loop (N/m; configs/controllers/pid_seed003_loop.toml).".to_string(),
        format!(
            "Reductions are smaller than the seed's: our passive car peaks at {pa:.3} m/s² and {pt:.4} m on this bump, the seed's Table 4 at 3.847 m/s² and 0.038 m (its own untuned section gives 6.7 m/s² and 0.081 m for the same passive car), so the seed's passive figures are not those of the Table 3 car on a 1 Hz, 4 cm bump and its percentages do not carry over."
        ),
    ];
    if let Some((ra, rd)) = rigid {
        notes.push(format!(
            "A locked (rigid) suspension does not reach the seed's figures either: on this bump it peaks at {ra:.3} m/s² and {rd:.4} m of tire deflection, above passive, because the bump's acceleration onset excites the undamped body-on-tire mode (no tire damping in this benchmark), which overshoots the road's own acceleration. Lowering all three needs damping of the body, which the PID on the body displacement adds."
        ));
    }
    let reproduced = ca < pa && ct < pt && cd < pd;
    if reproduced {
        notes.push(format!(
            "Ranking reproduced: the ZN PID lowers the peak sprung acceleration ({ca:.3} against {pa:.3} m/s²), the suspension travel ({ct:.4} against {pt:.4} m) and the tire deflection ({cd:.4} against {pd:.4} m). It depends on the actuator ECU's force-servo bandwidth, which the seed does not give (configs/vehicles/seed003_hydraulic.toml lists the sweep)."
        ));
    } else {
        notes.push(format!(
            "Ranking not reproduced: the ZN PID gives a peak sprung acceleration of {ca:.3} against {pa:.3} m/s² passive, suspension travel {ct:.4} against {pt:.4} m and tire deflection {cd:.4} against {pd:.4} m."
        ));
    }
    if !constraints_ok {
        notes.push(format!(
            "Constraint violated: force ratio {pf:.3} / {cf:.3}, travel ratio {ptr:.3} / {ctr:.3}, tire-load ratio {pl:.3} / {cl:.3} (passive / PID)."
        ));
    }
    Ok(SeedTable {
        title:
            "Seed 003 Table 4: ZN-tuned PID vs passive, hydraulic quarter car, 4 cm bump at 1 Hz"
                .into(),
        source: pubd.source,
        columns: vec![
            col("passive / Kcr", ""),
            col("PID / Pcr", ""),
            col("reduction", "%"),
        ],
        rows,
        ranking_reproduced: reproduced,
        constraints_satisfied: constraints_ok,
        notes,
    })
}
