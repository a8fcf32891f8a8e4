//! The suspension seed tables (seeds 001–004), run in-process on our models, with the seeds'
//! published figures (`configs/published/seed00N.toml`) beside ours.
//!
//! Every table has one shape, [`SeedTable`]: a title, the seed table it comes from, columns
//! (name and unit), rows (a label, our figures and the seed's, one [`Cell`] per column),
//! whether the seed's ranking is reproduced on our models, and notes — where the ranking is
//! not reproduced, or physics or a missing seed figure forbids a comparison, a note says so.
//! Tables serialise (serde) to JSON for the renderers: cells are numbers, strings, booleans or
//! `null` (no figure).

use std::path::{Path, PathBuf};

use controllers::tuning::{CriticalSearchConfig, Seed003Loop, Seed003LoopConfig};
use plant::metrics::{StepSpec, step_metrics};
use plant::params::VehicleParams;
use plant::scenario::{RunResult, Scenario, run};
use serde::{Deserialize, Serialize};

use super::{Error, PidLoop, build_law, read_table, typed};

/// One table cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Cell {
    /// A figure, in the column's unit.
    Num(f64),
    /// A label (e.g. a comfort band).
    Text(String),
    /// A yes/no check.
    Flag(bool),
    /// No figure (the seed gives none, or it cannot be measured).
    None,
}

impl From<f64> for Cell {
    fn from(x: f64) -> Self {
        Self::Num(x)
    }
}

impl From<Option<f64>> for Cell {
    fn from(x: Option<f64>) -> Self {
        x.map_or(Self::None, Self::Num)
    }
}

/// A column: name and unit (`""` when dimensionless or text).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Column {
    /// Column name.
    pub name: String,
    /// Unit.
    pub unit: String,
}

/// A row: label, our figures, the seed's (same length as the columns).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Row label (e.g. "sine / MPC").
    pub label: String,
    /// Our figures.
    pub ours: Vec<Cell>,
    /// The seed's published figures.
    pub seed: Vec<Cell>,
}

/// A seed table with our figures beside the seed's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedTable {
    /// Title.
    pub title: String,
    /// Seed table / section the published figures come from.
    pub source: String,
    /// Columns.
    pub columns: Vec<Column>,
    /// Rows.
    pub rows: Vec<Row>,
    /// The seed's ranking (as stated in `notes`) holds on our models.
    pub ranking_reproduced: bool,
    /// Every seed constraint holds in every run of the table.
    pub constraints_satisfied: bool,
    /// What differs from the seed and why; never empty when `ranking_reproduced` is false.
    pub notes: Vec<String>,
}

fn col(name: &str, unit: &str) -> Column {
    Column {
        name: name.into(),
        unit: unit.into(),
    }
}

/// Where the repository's `configs/` folder is, for a scenario or controller name.
#[derive(Debug, Clone)]
pub struct Configs {
    /// The `configs/` folder.
    pub root: PathBuf,
}

impl Configs {
    /// `configs/` under a repository root.
    #[must_use]
    pub fn new(repo: &Path) -> Self {
        Self {
            root: repo.join("configs"),
        }
    }
    fn scenario(&self, name: &str) -> Result<Scenario, Error> {
        Ok(Scenario::load(self.root.join("scenarios").join(name))?)
    }
    fn controller(&self, name: &str) -> PathBuf {
        self.root.join("controllers").join(name)
    }
    fn published(&self, name: &str) -> PathBuf {
        self.root.join("published").join(name)
    }
}

fn run_law(c: &Configs, s: &Scenario, law: &str, cfg: Option<&str>) -> Result<RunResult, Error> {
    let p = cfg.map(|n| c.controller(n));
    let mut l = build_law(law, p.as_deref(), s)?;
    Ok(run(s, l.as_mut())?)
}

fn max_corner(r: &RunResult, f: impl Fn(&plant::scenario::CornerMetrics) -> f64) -> f64 {
    r.metrics.corners.iter().map(f).fold(0.0, f64::max)
}

// ---------------------------------------------------------------- seed 001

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

// ---------------------------------------------------------------- seed 002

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

// ---------------------------------------------------------------- seed 003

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

// ---------------------------------------------------------------- seed 004

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct StepFigures {
    overshoot_pct: f64,
    settling_s: f64,
    rise_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed004Published {
    source: String,
    requirements: StepFigures,
    passive: StepFigures,
    pid: StepFigures,
}

/// Seed 004: step response of the body (overshoot, 2 % settling time, 10–90 % rise time) for
/// the passive car and the root-locus PID, with the seed's requirements.
///
/// # Errors
/// Missing or invalid files, or a run that fails.
pub fn seed004(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed004.toml");
    let pubd: Seed004Published = typed(read_table(&pp)?, &pp)?;
    let s = c.scenario("seed004_step.toml")?;
    let plant::road::Profile::Step(step) = &s.road.profile else {
        return Err(Error::Published {
            path: s.path.clone(),
            what: "seed 004's scenario must be a step road".into(),
        });
    };
    let fs = s.file.loop_rate_hz;
    let mut figs = Vec::new();
    for (law, cfg) in [("passive", None), ("pid", Some("pid_seed004_loop.toml"))] {
        let r = run_law(c, &s, law, cfg)?;
        let y = r.log.column(1);
        let spec = StepSpec {
            step_time_s: step.start_s,
            initial_value: 0.0,
            final_value: step.height_m,
            settling_band: 0.02,
        };
        let m = step_metrics(&y, fs, &spec).map_err(|e| Error::Published {
            path: s.path.clone(),
            what: format!("step metrics: {e}"),
        })?;
        figs.push((law, m));
    }
    let req = pubd.requirements;
    let mut rows = Vec::new();
    for ((law, m), seed) in figs.iter().zip([pubd.passive, pubd.pid]) {
        rows.push(Row {
            label: (*law).to_string(),
            ours: vec![
                m.overshoot_pct.into(),
                m.settling_time_s.into(),
                m.rise_time_s.into(),
            ],
            seed: vec![
                seed.overshoot_pct.into(),
                seed.settling_s.into(),
                seed.rise_s.into(),
            ],
        });
    }
    rows.push(Row {
        label: "requirement (≤)".into(),
        ours: vec![Cell::None, Cell::None, Cell::None],
        seed: vec![
            req.overshoot_pct.into(),
            req.settling_s.into(),
            req.rise_s.into(),
        ],
    });
    let (p, a) = (figs[0].1, figs[1].1);
    let inf = f64::INFINITY;
    let (ps, as_) = (
        p.settling_time_s.unwrap_or(inf),
        a.settling_time_s.unwrap_or(inf),
    );
    let (pr, ar) = (p.rise_time_s.unwrap_or(inf), a.rise_time_s.unwrap_or(inf));
    let mut notes = vec!["Body displacement step response to the road step of configs/roads/seed004_step.toml; times from the step.".to_string()];
    let reproduced = a.overshoot_pct < p.overshoot_pct && as_ < ps && ar <= pr;
    if !reproduced {
        notes.push(format!(
            "Ranking not fully reproduced: PID overshoot {:.1} % vs passive {:.1} %, settling {as_:.3} vs {ps:.3} s, rise {ar:.3} vs {pr:.3} s (the seed: PID lower overshoot, shorter settling and rise).",
            a.overshoot_pct, p.overshoot_pct
        ));
    }
    let meets = a.overshoot_pct <= req.overshoot_pct && as_ <= req.settling_s && ar <= req.rise_s;
    if !meets {
        notes.push(format!(
            "The PID does not meet all of the seed's requirements on our model (overshoot ≤ {} %, settling ≤ {} s, rise ≤ {} s).",
            req.overshoot_pct, req.settling_s, req.rise_s
        ));
    }
    notes.push("The seed's PID output enters its loop where the road does; here it is a force through the suspension spring (configs/controllers/pid_seed004_loop.toml), limited by the command message's ±8 kN.".into());
    Ok(SeedTable {
        title: "Seed 004: step response, passive vs root-locus PID, quarter car".into(),
        source: pubd.source,
        columns: vec![
            col("overshoot", "%"),
            col("settling time (2 %)", "s"),
            col("rise time (10–90 %)", "s"),
        ],
        rows,
        ranking_reproduced: reproduced,
        constraints_satisfied: true,
        notes,
    })
}

/// All four tables, seed order.
///
/// # Errors
/// The first table that fails.
pub fn all(c: &Configs) -> Result<Vec<SeedTable>, Error> {
    Ok(vec![seed001(c)?, seed002(c)?, seed003(c)?, seed004(c)?])
}
