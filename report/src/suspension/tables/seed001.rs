//! Seed 001: BSMC vs PID vs passive over the bump (quarter, half, full car).

use super::*;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed001Published {
    source: String,
    claim: String,
    ranking: Vec<String>,
}

/// One car on one road: label, scenario, BSMC file, and whether the label names the speed.
struct CarRun {
    car: &'static str,
    scenario: &'static str,
    bsmc: &'static str,
    label_speed: bool,
}

/// The cars of the table. Seed 001 gives no road for its full car: it runs at Table 3's
/// 20 m/s like the others, and at 10 m/s, where the bump's crest acceleration is below g
/// (`configs/roads/seed001_bump_10mps.toml`).
const CARS: [CarRun; 4] = [
    CarRun {
        car: "quarter",
        scenario: "seed001_quarter_bump.toml",
        bsmc: "bsmc_seed001_quarter.toml",
        label_speed: false,
    },
    CarRun {
        car: "half",
        scenario: "seed001_half_bump.toml",
        bsmc: "bsmc_seed001_half.toml",
        label_speed: false,
    },
    CarRun {
        car: "full",
        scenario: "seed001_full_bump.toml",
        bsmc: "bsmc_seed001_full.toml",
        label_speed: true,
    },
    CarRun {
        car: "full",
        scenario: "seed001_full_bump_10mps.toml",
        bsmc: "bsmc_seed001_full.toml",
        label_speed: true,
    },
];

/// The vehicle's gravity, m/s² (seed 001's cars).
fn gravity(v: &VehicleParams) -> Option<f64> {
    match v {
        VehicleParams::QuarterNonlinear(p) => Some(p.gravity_mps2),
        VehicleParams::HalfNonlinear(p) => Some(p.gravity_mps2),
        VehicleParams::FullNonlinear(p) => Some(p.gravity_mps2),
        _ => None,
    }
}

/// Peak vertical acceleration of the road under a wheel on a `A·(1 − cos(2π·s/L))` bump at
/// speed V: `A·(2π·V/L)²` (seed 001 §1.1.3 with A its half height), m/s².
fn crest_accel_mps2(s: &Scenario) -> Option<f64> {
    match &s.road.profile {
        plant::road::Profile::CosineBump(b) => {
            let w = std::f64::consts::TAU * s.road.speed.mps() / b.length_m;
            Some(b.amplitude_m * w * w)
        }
        _ => None,
    }
}

/// Longest total time any wheel of a run spends off the road (zero tire load), s.
fn airborne_s(r: &RunResult) -> f64 {
    let fs = r.metrics.loop_rate_hz;
    (0..4)
        .filter(|&c| r.log.corner_used[c])
        .map(|c| {
            let off = r
                .log
                .corner_column("tire_force_n", c)
                .iter()
                .filter(|f| **f <= 0.0)
                .count();
            #[allow(clippy::cast_precision_loss)]
            let t = off as f64 / fs;
            t
        })
        .fold(0.0, f64::max)
}

/// Whether the table's PID loop measures the body displacement only.
fn pid_sees_body_only(c: &Configs) -> Result<bool, Error> {
    let pl = PidLoop::load(&c.controller("pid_seed001_loop.toml"))?;
    Ok(pl.config.measured == crate::suspension::PidMeasured::Body)
}

/// Seed 001: passive, PID (Table 2) and BSMC on the quarter, half and full car over the seed's
/// bump: peak body displacement and acceleration, and the three constraints as ratios
/// (≤ 1 satisfied; the tire-load ratio must stay below 1). The full car runs at two speeds;
/// where a wheel leaves the road a note gives the bump's crest acceleration and each run's
/// time off the road.
///
/// # Errors
/// Missing or invalid files, or a run that fails.
pub fn seed001(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed001.toml");
    let pubd: Seed001Published = typed(read_table(&pp)?, &pp)?;
    let mut rows = Vec::new();
    let mut reproduced = true;
    let mut all_ok = true;
    let mut notes = vec![format!("Seed claim: {}.", pubd.claim)];
    for cr in &CARS {
        let s = c.scenario(cr.scenario)?;
        let speed = s.road.speed.mps();
        let car = if cr.label_speed {
            format!("{} ({speed:.0} m/s)", cr.car)
        } else {
            cr.car.to_string()
        };
        let (travel_lim, force_lim) = s.limits().unwrap_or((f64::INFINITY, f64::INFINITY));
        let mut figs = Vec::new();
        let mut off_road = Vec::new();
        let mut why = Vec::new();
        for law in &pubd.ranking {
            let cfg = match law.as_str() {
                "bsmc" => Some(cr.bsmc),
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
            let air = airborne_s(&r);
            if air > 0.0 {
                off_road.push(format!(
                    "{law} {:.0} ms (tire-load ratio {tire:.2})",
                    air * 1000.0
                ));
                match law.as_str() {
                    "passive" => why.push("No controller changes the passive car."),
                    "pid" if pid_sees_body_only(c)? => why.push(
                        "Seed 001's PID (Table 2) acts on the body displacement only and does not see the wheels.",
                    ),
                    _ => {}
                }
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
        if cr.label_speed || !off_road.is_empty() {
            let crest = match (crest_accel_mps2(&s), gravity(&s.vehicle)) {
                (Some(a), Some(g)) => format!(
                    "the bump's crest acceleration (H/2)·(2πV/L)² (H its height) is {a:.1} m/s² ({:.2} g) at {speed:.0} m/s; ",
                    a / g
                ),
                _ => String::new(),
            };
            notes.push(if off_road.is_empty() {
                format!("{car} car: {crest}every wheel stays on the road in every run.")
            } else {
                format!(
                    "{car} car: {crest}wheels leave the road (per run, the worst wheel's total time off it): {}. {}",
                    off_road.join(", "),
                    why.join(" ")
                )
                .trim_end()
                .to_string()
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
        "Seed 001 gives no road or speed for its full car (Table 5): it runs over the quarter car's bump at the half car's 20 m/s (Table 3) and at a lower speed (configs/scenarios/seed001_full_bump_10mps.toml). Its tires are undamped, as the seed models them; its BSMC adds a tire-load feedback not in the seed (configs/controllers/bsmc_seed001_full.toml)."
            .into(),
    );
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
