//! Seed 004: step response of the passive and the root-locus PID quarter car.

use super::*;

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
