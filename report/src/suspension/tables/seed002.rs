//! Seed 002 Table 1: passive vs PID vs MPC on the quarter car.

use super::*;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed002Row {
    road: String,
    controller: String,
    max_accel_mps2: f64,
    rms_accel_mps2: f64,
    comfort: String,
    #[serde(default)]
    max_displacement_m: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed002Published {
    source: String,
    row: Vec<Seed002Row>,
}

/// Seed 002 Table 1: passive, PID (Ziegler–Nichols on the loop) and MPC on the sine, step and
/// random road: maximum and RMS body acceleration, comfort band (ours: the ISO 2631-1 band of
/// the Wk-weighted RMS; the seed's: its own words), maximum body displacement.
///
/// # Errors
/// Missing or invalid files, or a run that fails.
pub fn seed002(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed002.toml");
    let pubd: Seed002Published = typed(read_table(&pp)?, &pp)?;
    let mut rows = Vec::new();
    let mut reproduced = true;
    let mut notes = Vec::new();
    for road in ["sine", "step", "random"] {
        let s = c.scenario(&format!("seed002_{road}.toml"))?;
        let mut figs = Vec::new();
        for law in ["passive", "pid", "mpc"] {
            let cfg = match law {
                "pid" => Some("pid_seed002_loop.toml"),
                "mpc" => Some("mpc_seed002_table1.toml"),
                _ => None,
            };
            let r = run_law(c, &s, law, cfg)?;
            let m = &r.metrics.ride;
            let p = pubd
                .row
                .iter()
                .find(|x| x.road == road && x.controller == law)
                .ok_or_else(|| Error::Published {
                    path: pp.clone(),
                    what: format!("no row for {road} / {law}"),
                })?;
            figs.push((law, m.peak_accel_mps2, m.rms_accel_mps2));
            rows.push(Row {
                label: format!("{road} / {law}"),
                ours: vec![
                    m.peak_accel_mps2.into(),
                    m.rms_accel_mps2.into(),
                    m.weighted_rms_mps2.into(),
                    Cell::Text(m.comfort.clone()),
                    m.peak_heave_m.into(),
                ],
                seed: vec![
                    p.max_accel_mps2.into(),
                    p.rms_accel_mps2.into(),
                    Cell::None,
                    Cell::Text(p.comfort.clone()),
                    p.max_displacement_m.into(),
                ],
            });
        }
        // Seed ranking: MPC < PID < passive on both maximum and RMS acceleration.
        for (better, worse) in [(2, 1), (1, 0)] {
            let (b, w) = (figs[better], figs[worse]);
            if !(b.1 < w.1 && b.2 < w.2) {
                reproduced = false;
                notes.push(format!(
                    "{road}: {} does not beat {} on both maximum ({:.3} vs {:.3} m/s²) and RMS ({:.3} vs {:.3} m/s²) acceleration.",
                    b.0, w.0, b.1, w.1, b.2, w.2
                ));
            }
        }
    }
    notes.push("Seed 002 does not reproduce its car's parameters: the Lin-Kanellakopoulos benchmark quarter car (configs/vehicles/seed002_quarter.toml) stands in; its random road is unspecified (ISO 8608 class D at 20 m/s here). Absolute figures therefore differ; the ranking is the comparison. The MPC runs at a 10 ms period and also tracks the body velocity and the travel (configs/controllers/mpc_seed002_table1.toml); its peak on the ideal step and the rough road is its full-force reaction, within one MPC period, to the tire-deflection jump it measures.".into());
    notes.push("Comfort: ours is the ISO 2631-1 band of the Wk-weighted RMS (its own column); the seed's words (good / mean / bad / very bad) are its own scale.".into());
    Ok(SeedTable {
        title: "Seed 002 Table 1: passive vs PID vs MPC, quarter car".into(),
        source: pubd.source,
        columns: vec![
            col("max body acceleration", "m/s²"),
            col("RMS body acceleration", "m/s²"),
            col("Wk-weighted RMS", "m/s²"),
            col("comfort", ""),
            col("max body displacement", "m"),
        ],
        rows,
        ranking_reproduced: reproduced,
        constraints_satisfied: true,
        notes,
    })
}
