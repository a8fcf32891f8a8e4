//! Seed 004: step response of the passive and the root-locus PID quarter car.

use controllers::Controller;
use controllers::mpc::discretize_zoh;
use controllers::pid::{Pid, PidInput};
use nalgebra::{DMatrix, DVector};
use plant::models::QuarterCar;
use plant::road::{Road, Wheel};

use super::*;
use crate::suspension::force_cmd_limit;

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

/// Seed 004's own loop on our model: unity feedback around the road-to-body transfer function
/// `Zs/Q` of our linear quarter car, the PID's output taking the place of the road input `Q`
/// and the road profile the reference (seed 004's closed loop `C·G/(1 + C·G)`). The model is
/// discretised exactly (zero-order hold) at the scenario's loop period and the PID is the
/// controller of `pid_seed004_root_locus.toml` stepped at that period. Returns the body
/// displacement per tick.
fn seed_loop_response(s: &Scenario, pid: &Pid) -> Result<Vec<f64>, Error> {
    let bad = |what: &str| Error::Invalid {
        path: s.path.clone(),
        what: what.into(),
    };
    let VehicleParams::QuarterLinear(p) = &s.vehicle else {
        return Err(bad("seed 004 needs the linear quarter car"));
    };
    let car = QuarterCar::new(p).map_err(|e| bad(&format!("vehicle: {e}")))?;
    let ss = car.passive().state_space();
    let dt = 1.0 / s.file.loop_rate_hz;
    let a = DMatrix::from_column_slice(4, 4, ss.a.as_slice());
    let b = DMatrix::from_column_slice(4, 3, ss.b.as_slice());
    let (ad, bd) = discretize_zoh(&a, &b, dt).ok_or_else(|| bad("loop period"))?;
    // y row 3 is zs (QuarterCar::state_space).
    let zs_row = ss.c.row(3).transpose();
    let road = Road::new(&s.road, 0.0, 0).map_err(|e| bad(&format!("road: {e}")))?;
    let n = (s.file.duration_s * s.file.loop_rate_hz).round() as usize;
    let (mut x, mut u) = (DVector::zeros(4), DVector::zeros(3));
    let mut st = pid.new_state();
    let mut q_prev = 0.0;
    let mut y = Vec::with_capacity(n);
    for k in 0..n {
        let zs = zs_row.dot(&x.fixed_rows::<4>(0));
        y.push(zs);
        let r = road.at(Wheel::FrontLeft, k as f64 * dt).z_m;
        let q = pid
            .step(
                &mut st,
                &PidInput {
                    setpoint: r,
                    measurement: zs,
                },
                dt,
            )
            .output;
        // u = [actuator force, zr, żr]: the PID's output drives the road inputs.
        u[1] = q;
        u[2] = if k == 0 { 0.0 } else { (q - q_prev) / dt };
        q_prev = q;
        x = &ad * &x + &bd * &u;
    }
    Ok(y)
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
        return Err(Error::Invalid {
            path: s.path.clone(),
            what: "seed 004's scenario must be a step road".into(),
        });
    };
    let fs = s.file.loop_rate_hz;
    let spec = StepSpec {
        step_time_s: step.start_s,
        initial_value: 0.0,
        final_value: step.height_m,
        settling_band: 0.02,
    };
    let metrics = |y: &[f64]| {
        step_metrics(y, fs, &spec).map_err(|e| Error::Invalid {
            path: s.path.clone(),
            what: format!("step metrics: {e}"),
        })
    };
    let loop_file = "pid_seed004_loop.toml";
    let loop_path = c.controller(loop_file);
    let pid = Pid::new(PidLoop::load(&loop_path)?.pid_config(&s, &loop_path)?).map_err(|e| {
        Error::Invalid {
            path: loop_path.clone(),
            what: format!("gains: {e}"),
        }
    })?;
    let passive_run = run_law(c, &s, "passive", None)?;
    let in_loop_run = run_law(c, &s, "pid", Some(loop_file))?;
    let passive = metrics(&passive_run.log.column(1))?;
    let seed_loop = metrics(&seed_loop_response(&s, &pid)?)?;
    let in_loop = metrics(&in_loop_run.log.column(1))?;
    // The constraints of the runs on the plant: the force within the command message's range
    // (seed 004 gives no actuator and no travel limit), the dynamic tire load below the static.
    let force_limit_n = force_cmd_limit();
    let checks: Vec<(&str, f64, f64)> =
        [("passive", &passive_run), ("pid in the loop", &in_loop_run)]
            .into_iter()
            .map(|(l, r)| {
                (
                    l,
                    max_corner(r, |k| k.force_peak_n) / force_limit_n,
                    max_corner(r, |k| k.tire_load_ratio),
                )
            })
            .collect();
    let constraints_ok = checks.iter().all(|(_, f, t)| *f <= 1.0 + 1e-9 && *t < 1.0);
    let req = pubd.requirements;
    let figs = |m: &plant::metrics::StepMetrics| {
        vec![
            m.overshoot_pct.into(),
            m.settling_time_s.into(),
            m.rise_time_s.into(),
        ]
    };
    let published =
        |f: StepFigures| vec![f.overshoot_pct.into(), f.settling_s.into(), f.rise_s.into()];
    let none = || vec![Cell::None, Cell::None, Cell::None];
    let rows = vec![
        Row {
            label: "passive".into(),
            ours: figs(&passive),
            seed: published(pubd.passive),
        },
        Row {
            label: "pid, the seed's loop (output in place of the road)".into(),
            ours: figs(&seed_loop),
            seed: published(pubd.pid),
        },
        Row {
            label: "pid in the loop, force between body and wheel".into(),
            ours: figs(&in_loop),
            seed: none(),
        },
        Row {
            label: "requirement (≤)".into(),
            ours: none(),
            seed: published(req),
        },
    ];
    let inf = f64::INFINITY;
    // (overshoot, settling, rise), a missing settling or rise time counting as never.
    let key = |m: &plant::metrics::StepMetrics| {
        (
            m.overshoot_pct,
            m.settling_time_s.unwrap_or(inf),
            m.rise_time_s.unwrap_or(inf),
        )
    };
    let (p, a, f) = (key(&passive), key(&seed_loop), key(&in_loop));
    let beats = |x: (f64, f64, f64)| x.0 < p.0 && x.1 < p.1 && x.2 < p.2;
    let reproduced = beats(a);
    let mut notes = vec![
        "Body displacement step response to the road step of configs/roads/seed004_step.toml; times from the step.".to_string(),
        "The seed closes unity feedback around its road-to-body transfer function Zs/Q with the road profile as the reference: the PID's output takes the place of the road input. The second row is that loop on our model (its exact zero-order-hold discretisation at the loop period, the PID of configs/controllers/pid_seed004_root_locus.toml), which is the ranking compared with the seed.".to_string(),
    ];
    if !reproduced {
        notes.push(format!(
            "Ranking not fully reproduced: the seed's loop gives overshoot {:.1} % vs passive {:.1} %, settling {:.3} vs {:.3} s, rise {:.3} vs {:.3} s (the seed: PID lower overshoot, shorter settling and rise).",
            a.0, p.0, a.1, p.1, a.2, p.2
        ));
    }
    if !(a.0 <= req.overshoot_pct && a.1 <= req.settling_s && a.2 <= req.rise_s) {
        notes.push(format!(
            "The seed's loop does not meet all of the seed's requirements on our model (overshoot ≤ {} %, settling ≤ {} s, rise ≤ {} s).",
            req.overshoot_pct, req.settling_s, req.rise_s
        ));
    }
    notes.push(format!(
        "An actuator cannot stand in for the road on a car: the bus commands a force between body and wheel. The same gains in the loop through that actuator (configs/controllers/pid_seed004_loop.toml: the output as a suspension displacement realised through the spring, limited by the command message's ±{force_limit_n:.0} N) {} the passive car: overshoot {:.1} %, settling {}, rise {:.3} s. Seed 004's gains are tuned for its own loop, not for a force actuator.",
        if beats(f) { "beat" } else { "do not beat" },
        f.0,
        if f.1.is_finite() { format!("{:.3} s", f.1) } else { "never (within the run)".into() },
        f.2
    ));
    notes.push(format!(
        "Constraints on the plant (seed 004 gives no actuator or travel limit: the force is held to the command message's ±{force_limit_n:.0} N, the tire load below the static load): {}. The seed's loop is an analysis of its transfer function and has no actuator to bound.",
        checks
            .iter()
            .map(|(l, f, t)| format!("{l} force {f:.3} of the limit, dynamic/static tire load {t:.3}"))
            .collect::<Vec<_>>()
            .join("; ")
    ));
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
        constraints_satisfied: constraints_ok,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use controllers::pid::{ParallelGains, PidConfig};

    use super::*;

    /// P-only in the seed's loop: the body settles at `K·G(0)/(1 + K·G(0))` of the step, and
    /// `G(0) = 1` for the road-to-body transfer function (static deflections cancel), so at
    /// `K/(1 + K)` — an oracle independent of the discretisation.
    #[test]
    fn p_only_seed_loop_settles_at_k_over_one_plus_k() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let c = Configs::new(&root);
        let mut s = c.scenario("seed004_step.toml").unwrap();
        s.file.duration_s = 12.0;
        let plant::road::Profile::Step(step) = &s.road.profile else {
            panic!("step road")
        };
        let h = step.height_m;
        for k in [0.25, 0.5, 1.0] {
            let pid = Pid::new(PidConfig::from_gains(ParallelGains {
                kp: k,
                ki: 0.0,
                kd: 0.0,
            }))
            .unwrap();
            let y = seed_loop_response(&s, &pid).unwrap();
            let last = *y.last().unwrap();
            approx::assert_relative_eq!(last / h, k / (1.0 + k), max_relative = 1e-6);
        }
    }
}
