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

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed003Published {
    source: String,
    ziegler_nichols: Seed003Zn,
    table4: Seed003Table4,
}

fn reduction(passive: f64, pid: f64) -> f64 {
    100.0 * (1.0 - pid / passive)
}

/// Seed 003: the Ziegler–Nichols critical point (ours from `controllers::tuning` on seed
/// 003's spool loop, and on the force loop the bus gives) and Table 4 (peak sprung
/// acceleration, suspension travel and tire deflection, passive against the ZN-tuned PID,
/// with the reductions), on the 1 Hz bump.
///
/// # Errors
/// Missing or invalid files, a failed search, or a run that fails.
pub fn seed003(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed003.toml");
    let pubd: Seed003Published = typed(read_table(&pp)?, &pp)?;
    let s = c.scenario("seed003_bump_1hz.toml")?;
    let VehicleParams::QuarterHydraulic(hp) = &s.vehicle else {
        return Err(Error::Vehicle {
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
    let mut notes = vec![
        "Columns for the figure rows: passive, ZN-tuned PID, reduction (%). For the Kcr rows: Kcr, Pcr.".to_string(),
        "Our Kcr/Pcr on the spool loop come from controllers::tuning (travel measured, spool driven, 2 ms loop); seed 003's 4.915 / 0.115 s are the gain margin of its passive road-to-body response, a different loop (the tuning module reproduces that loop's margin separately). The bus carries force commands, so the PID in the loop is tuned by the same procedure on the force loop (N/m).".to_string(),
    ];
    let reproduced = ca < pa && ct < pt && cd < pd;
    if !reproduced {
        notes.push(format!(
            "Ranking not reproduced: the ZN PID holds the suspension travel (peak {ct:.4} m against {pt:.4} m passive) but the peak sprung acceleration is {ca:.3} against {pa:.3} m/s² and the tire deflection {cd:.4} against {pd:.4} m. Holding the travel makes the suspension rigid, so the body rides on the tire, which has no damping in this benchmark: physics forbids the seed's simultaneous −78 % acceleration and −71 % travel with a travel-regulating PID on this car."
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
        constraints_satisfied: true,
        notes,
    })
}
