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

/// The bounds Table 1's runs are checked against. The seed gives none (it bounds Fc by
/// F_lower/F_upper without values), so they are the MPC's own (`u_max`, `z_max` of
/// `mpc_seed002_table1.toml`, symmetric), and the PID must be given the same force bound
/// (`loop.force_limit_n` of `pid_seed002_loop.toml`) for the comparison to be like for like.
#[derive(Debug, Clone, Copy)]
struct Seed002Limits {
    force_n: f64,
    travel_m: f64,
}

const MPC_FILE: &str = "mpc_seed002_table1.toml";
const PID_FILE: &str = "pid_seed002_loop.toml";

fn seed002_limits(c: &Configs) -> Result<Seed002Limits, Error> {
    let mp = c.controller(MPC_FILE);
    let mpc = crate::suspension::MpcLawFile::load(&mp)?.mpc;
    let bound = |lo: &[f64], hi: &[f64], what: &str| -> Result<f64, Error> {
        match (lo, hi) {
            (&[l], &[h]) if h > 0.0 && l == -h => Ok(h),
            _ => Err(Error::Invalid {
                path: mp.clone(),
                what: format!(
                    "{what}: Table 1's check needs one symmetric bound (the quarter car's one \
                     force and one travel), got {lo:?} / {hi:?}"
                ),
            }),
        }
    };
    let lim = Seed002Limits {
        force_n: bound(&mpc.u_min, &mpc.u_max, "u_min/u_max")?,
        travel_m: bound(&mpc.z_min, &mpc.z_max, "z_min/z_max")?,
    };
    let pp = c.controller(PID_FILE);
    let pid = PidLoop::load(&pp)?.config.force_limit_n;
    if pid != Some(lim.force_n) {
        return Err(Error::Invalid {
            path: pp,
            what: format!(
                "loop.force_limit_n = {pid:?} differs from the MPC's u_max = {} N ({MPC_FILE}): \
                 Table 1 compares the two under the same force bound",
                lim.force_n
            ),
        });
    }
    Ok(lim)
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seed002Published {
    source: String,
    row: Vec<Seed002Row>,
}

/// Dynamic over static tire load at the instant an ideal step of `height_m` reaches the wheel
/// (the tire deflects by the whole step before anything moves): `kt·h / ((ms + mu)·g)`.
fn step_tire_load_ratio(s: &Scenario) -> Option<f64> {
    let (VehicleParams::QuarterLinear(p), plant::road::Profile::Step(st)) =
        (&s.vehicle, &s.road.profile)
    else {
        return None;
    };
    let c = &p.car;
    (st.rise_s == 0.0).then(|| {
        c.tire_stiffness_n_per_m * st.height_m.abs()
            / ((c.sprung_mass_kg + c.unsprung_mass_kg) * p.gravity_mps2)
    })
}

/// Seed 002 Table 1: passive, PID (Ziegler–Nichols on the loop) and MPC on the sine, step and
/// random road: maximum and RMS body acceleration, comfort band (ours: the ISO 2631-1 band of
/// the Wk-weighted RMS; the seed's: its own words), maximum body displacement, and the three
/// constraints as ratios (peak force over u_max, peak travel over its limit, peak dynamic over
/// static tire load; the bounds from [`seed002_limits`]).
///
/// # Errors
/// Missing or invalid files, or a run that fails.
pub fn seed002(c: &Configs) -> Result<SeedTable, Error> {
    let pp = c.published("seed002.toml");
    let pubd: Seed002Published = typed(read_table(&pp)?, &pp)?;
    let mut rows = Vec::new();
    let mut reproduced = true;
    let mut notes = Vec::new();
    let mut all_ok = true;
    let lim = seed002_limits(c)?;
    let mut mpc_step: Option<(f64, f64, f64)> = None;
    for road in ["sine", "step", "random"] {
        let s = c.scenario(&format!("seed002_{road}.toml"))?;
        let step_bound = step_tire_load_ratio(&s);
        let step_start = match &s.road.profile {
            plant::road::Profile::Step(st) => Some(st.start_s),
            _ => None,
        };
        let mut figs = Vec::new();
        for law in ["passive", "pid", "mpc"] {
            let cfg = match law {
                "pid" => Some(PID_FILE),
                "mpc" => Some(MPC_FILE),
                _ => None,
            };
            let r = run_law(c, &s, law, cfg)?;
            let m = &r.metrics.ride;
            let p = pubd
                .row
                .iter()
                .find(|x| x.road == road && x.controller == law)
                .ok_or_else(|| Error::Invalid {
                    path: pp.clone(),
                    what: format!("no row for {road} / {law}"),
                })?;
            figs.push((law, m.peak_accel_mps2, m.rms_accel_mps2));
            if let (Some(t0), "mpc") = (step_start, law) {
                // Where the MPC's step peak is: the tick the step reaches the wheel, or later.
                let t = r.log.column(0);
                let a = r.log.column(2);
                let f = r.log.corner_column("actuator_force_n", 0);
                let k = (0..a.len())
                    .max_by(|&i, &j| a[i].abs().total_cmp(&a[j].abs()))
                    .unwrap_or(0);
                let later = (0..a.len())
                    .filter(|&i| t[i] >= t0 + 0.01)
                    .fold(0.0_f64, |m, i| m.max(a[i].abs()));
                mpc_step = Some((t[k] - t0, f[k], later));
            }
            let force = max_corner(&r, |k| k.force_peak_n) / lim.force_n;
            let travel = max_corner(&r, |k| k.travel_peak_m) / lim.travel_m;
            let tire = max_corner(&r, |k| k.tire_load_ratio);
            let ok = force <= 1.0 + 1e-9 && travel <= 1.0 && tire < 1.0;
            if !ok {
                all_ok = false;
                let why = match step_bound {
                    Some(b) if tire >= 1.0 => format!(
                        " The ideal {road} deflects the tire by its whole height before the wheel can move: dynamic/static load {b:.3} at that instant whatever the suspension does."
                    ),
                    _ if law == "passive" && travel > 1.0 => {
                        " The passive car has no actuator to hold its travel.".to_string()
                    }
                    _ => String::new(),
                };
                notes.push(format!(
                    "{road} / {law}: constraint violated (force ratio {force:.3}, travel ratio {travel:.3}, tire-load ratio {tire:.3}).{why}"
                ));
            }
            rows.push(Row {
                label: format!("{road} / {law}"),
                ours: vec![
                    m.peak_accel_mps2.into(),
                    m.rms_accel_mps2.into(),
                    m.weighted_rms_mps2.into(),
                    Cell::Text(m.comfort.clone()),
                    m.peak_heave_m.into(),
                    force.into(),
                    travel.into(),
                    tire.into(),
                    Cell::Flag(ok),
                ],
                seed: vec![
                    p.max_accel_mps2.into(),
                    p.rms_accel_mps2.into(),
                    Cell::None,
                    Cell::Text(p.comfort.clone()),
                    p.max_displacement_m.into(),
                    Cell::None,
                    Cell::None,
                    Cell::None,
                    Cell::None,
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
    notes.push(format!(
        "Seed 002 does not reproduce its car's parameters: the Lin-Kanellakopoulos benchmark quarter car (configs/vehicles/seed002_quarter.toml) stands in; its random road is unspecified (ISO 8608 class A at 20 m/s here: on the rougher roads measured some law lifts the wheel, configs/roads/seed002_random.toml lists them; the seed's passive RMS of 2.37 m/s² needs a road on which this car's wheel leaves the ground even passive). Absolute figures therefore differ; the ranking is the comparison. Limits (the seed gives none): |u| ≤ {} N, |travel| ≤ {} m, dynamic tire load below the static load.",
        lim.force_n, lim.travel_m
    ));
    let pid_loop = PidLoop::load(&c.controller(PID_FILE))?;
    let cp = pid_loop.critical_point(&c.scenario("seed002_sine.toml")?)?;
    let cp_text = cp.map_or(String::new(), |cp| {
        format!(
            " (measured: Kcr {:.1} kg, Pcr {:.2} ms; Kp = 0.6·Kcr, Ki = Kp/(0.5·Pcr) = {:.0} N·s/m)",
            cp.kcr,
            cp.pcr_s * 1000.0,
            0.6 * cp.kcr / (0.5 * cp.pcr_s)
        )
    });
    notes.push(format!("The PID is the seed's (eq. 5–6: error a_ref − a on the body acceleration, output the force), tuned by Ziegler–Nichols on that loop in the loop (configs/controllers/pid_seed002_loop.toml). Fed back, the acceleration makes Kp an added body mass, so the loop's critical gain is about the body mass and its period about two loop ticks{cp_text}; ZN's integral of the acceleration is then a strong body-velocity (skyhook) feedback. The MPC (Np 10, Nc 5, Ru 0.02, Qy 1 on the acceleration alone, at the 2 ms loop period, deflection rate from the body's force balance; configs/controllers/mpc_seed002_table1.toml, which lists the measured alternatives) predicts the acceleration from its state estimate."));
    if let Some((dt, f, later)) = mpc_step {
        let when = if dt < 0.5e-3 {
            "in the tick the step reaches the wheel".to_string()
        } else {
            format!("{:.0} ms after the step reaches the wheel", dt * 1000.0)
        };
        notes.push(format!(
            "Step: the MPC's peak is {when}, with {f:.0} N commanded in that tick; from 10 ms after the step on its acceleration stays below {later:.3} m/s². The ideal step moves the measured tire deflection by the whole 0.035 m within one tick; with Wang's measured increment Δxm = xm(k) − xm(k−1) the model carries that jump forward as if it repeated every tick (measured alternatives in the MPC file), so the MPC forms its increment against the state its model would have come from (increment = \"model\" in the MPC file: identical while the car follows the model, a jump enters as a new level)."
        ));
    }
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
            col("peak force / u_max", ""),
            col("peak travel / limit", ""),
            col("peak dynamic / static tire load", ""),
            col("all constraints hold", ""),
        ],
        rows,
        ranking_reproduced: reproduced,
        constraints_satisfied: all_ok,
        notes,
    })
}
