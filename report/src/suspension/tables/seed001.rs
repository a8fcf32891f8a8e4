//! Seed 001: BSMC vs PID vs passive over the bump (quarter, half, full car).

use super::*;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed001Published {
    source: String,
    claim: String,
    ranking: Vec<String>,
}

/// Seed 001: passive, PID (Table 2) and BSMC on the quarter, half and full car over the seed's
/// bump: peak body displacement and acceleration, and the three constraints as ratios
/// (≤ 1 satisfied; the tire-load ratio must stay below 1).
///
/// # Errors
/// Missing or invalid files, or a run that fails.
pub fn seed001(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed001.toml");
    let pubd: Seed001Published = typed(read_table(&pp)?, &pp)?;
    let cars = [
        (
            "quarter",
            "seed001_quarter_bump.toml",
            "bsmc_seed001_quarter.toml",
        ),
        ("half", "seed001_half_bump.toml", "bsmc_seed001_half.toml"),
        ("full", "seed001_full_bump.toml", "bsmc_seed001_full.toml"),
    ];
    let mut rows = Vec::new();
    let mut reproduced = true;
    let mut all_ok = true;
    let mut notes = vec![format!("Seed claim: {}.", pubd.claim)];
    for (car, scen, bsmc) in cars {
        let s = c.scenario(scen)?;
        let (travel_lim, force_lim) = s.limits().unwrap_or((f64::INFINITY, f64::INFINITY));
        let mut figs = Vec::new();
        for law in &pubd.ranking {
            let cfg = match law.as_str() {
                "bsmc" => Some(bsmc),
                "pid" => Some("pid_seed001_loop.toml"),
                _ => None,
            };
            let r = run_law(c, &s, law, cfg)?;
            let m = &r.metrics;
            let force = max_corner(&r, |k| k.force_peak_n) / force_lim;
            let travel = max_corner(&r, |k| k.travel_peak_m) / travel_lim;
            let tire = max_corner(&r, |k| k.tire_load_ratio);
            let ok = force <= 1.0 + 1e-9 && travel <= 1.0 && tire < 1.0;
            if !ok {
                all_ok = false;
                notes.push(format!(
                    "{car} car, {law}: constraint violated (force ratio {force:.3}, travel ratio {travel:.3}, tire-load ratio {tire:.3})."
                ));
            }
            figs.push((law.clone(), m.ride.peak_heave_m, m.ride.peak_accel_mps2));
            rows.push(Row {
                label: format!("{car} / {law}"),
                ours: vec![
                    m.ride.peak_heave_m.into(),
                    m.ride.peak_accel_mps2.into(),
                    force.into(),
                    travel.into(),
                    tire.into(),
                    Cell::Flag(ok),
                ],
                seed: vec![
                    Cell::None,
                    Cell::None,
                    Cell::None,
                    Cell::None,
                    Cell::None,
                    Cell::Flag(true),
                ],
            });
        }
        for w in figs.windows(2) {
            let (better, worse) = (&w[0], &w[1]);
            if !(better.1 < worse.1 && better.2 < worse.2) {
                reproduced = false;
                notes.push(format!(
                    "{car} car: {} does not beat {} on both peak displacement ({:.4} vs {:.4} m) and peak acceleration ({:.3} vs {:.3} m/s²).",
                    better.0, worse.0, better.1, worse.1, better.2, worse.2
                ));
            }
        }
    }
    notes.push(
        "The seed publishes no figures for these runs (only the ranking claim): the seed columns are empty; the constraint column holds the seed's claim that all three hold."
            .into(),
    );
    Ok(SeedTable {
        title: "Seed 001: BSMC vs PID vs passive over the bump (quarter, half, full car)".into(),
        source: pubd.source,
        columns: vec![
            col("peak body displacement", "m"),
            col("peak body acceleration", "m/s²"),
            col("max |u| / u_max", ""),
            col("max |travel| / limit", ""),
            col("max dynamic / static tire load", ""),
            col("all constraints hold", ""),
        ],
        rows,
        ranking_reproduced: reproduced,
        constraints_satisfied: all_ok,
        notes,
    })
}
