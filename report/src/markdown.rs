//! Markdown rendering of the seed tables: seed 000's braking tables ([`crate::braking`]) and the
//! suspension tables of seeds 001–004 ([`crate::suspension::tables`]), ours beside the seed's.
//!
//! The renderer only formats the structs the table functions return (the same structs the
//! tests assert on); it computes nothing.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::braking::{
    Cell, Files, KeptRun, MAX_FLOOR_RATIO, MAX_LOCK_S, Outcome, RideRow, Seed000, fmt_num,
    short_label, surface_label,
};
use crate::suspension::tables::{Cell as TCell, SeedTable};

/// Mark of a seed figure below the physical floor.
pub const IMPOSSIBLE: &str = "✗";

/// Text of a figure of ours that is not available.
pub const NOT_AVAILABLE: &str = "n/a";

fn ours_distance(c: &Cell) -> String {
    match &c.ours {
        Outcome::Ran(s) => fmt_num(s.distance_m),
        Outcome::NotAvailable(_) => NOT_AVAILABLE.into(),
    }
}

fn ours_time(c: &Cell) -> String {
    match &c.ours {
        Outcome::Ran(s) => fmt_num(s.time_s),
        Outcome::NotAvailable(_) => NOT_AVAILABLE.into(),
    }
}

fn seed_distance(c: &Cell) -> String {
    let mark = if c.seed_distance_impossible {
        format!(" {IMPOSSIBLE}")
    } else {
        String::new()
    };
    format!("{}{mark}", fmt_num(c.seed.distance_m))
}

fn seed_time(c: &Cell) -> String {
    let mark = if c.seed_time_impossible {
        format!(" {IMPOSSIBLE}")
    } else {
        String::new()
    };
    format!("{}{mark}", fmt_num(c.seed.time_s))
}

/// Seed 000's Tables 4 and 5, the ABS requirement check and the notes.
#[must_use]
pub fn seed000(t: &Seed000) -> String {
    let mut s = String::new();
    let v0 = fmt_num(t.implied_initial_speed_mps);
    let _ = writeln!(s, "## Seed 000 — braking (Tables 4 and 5)\n");
    let _ = writeln!(
        s,
        "Straight-line stops from {v0} m/s on a flat road with a 10 MPa pedal, seed 000's car \
         (7-DOF body on air springs, Magic Formula tires fitted to Table 4's μ). Distances in m, \
         times in s. *ours* is this code's closed-loop run, *seed* the published figure \
         ({}). {IMPOSSIBLE} marks a seed figure below the physical floor: shorter (or \
         faster) than any stop from {v0} m/s at the surface's peak μ, even with rolling \
         resistance and drag helping — physically impossible at this μ, so it is not matched. \
         `{NOT_AVAILABLE}`: the configuration could not be run (see the notes).\n",
        t.source
    );
    // Floors.
    let _ = writeln!(s, "### Physical floors at {v0} m/s\n");
    let _ = writeln!(
        s,
        "| Road surface | μp | μs | v0²/(2·μp·g) (m) | with rolling resistance and drag (m) | shortest time (s) | v0²/(2·μs·g) (m) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for (surface, f) in &t.floors {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            surface_label(*surface),
            fmt_num(f.peak_mu),
            fmt_num(f.sliding_mu),
            fmt_num(f.peak_m),
            fmt_num(f.strict_m),
            fmt_num(f.strict_time_s),
            fmt_num(f.sliding_m)
        );
    }
    // Table 4.
    let _ = writeln!(
        s,
        "\n### Table 4 — passive suspension without ABS\n\nThe seed's passive suspension \
         (conventional spring 65 kN/m, oil damper 11 085 N·s/m per wheel); the driver's \
         pressure reaches the wheels directly, so they lock.\n"
    );
    let _ = writeln!(
        s,
        "| Road surface | μp seed | μs seed | μp / μs ours | distance ours | distance seed | time ours | time seed | v0²/(2·μs·g) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (k, c) in t.table4.cells.iter().enumerate() {
        let (_, mp, ms) = &t.seed_mu[k];
        let f = &t.floors[k].1;
        let _ = writeln!(
            s,
            "| {} | {mp} | {ms} | {} / {} | {} | {} | {} | {} | {} |",
            surface_label(c.surface),
            fmt_num(f.peak_mu),
            fmt_num(f.sliding_mu),
            ours_distance(c),
            seed_distance(c),
            ours_time(c),
            seed_time(c),
            fmt_num(f.sliding_m)
        );
    }
    // Table 5.
    let header = |s: &mut String, what: &str| {
        let _ = write!(s, "| System |");
        for (surface, _) in &t.floors {
            let _ = write!(s, " {} {what} ours | seed |", short_label(*surface));
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "|---|{}", "---|---|".repeat(t.floors.len()));
    };
    let _ = writeln!(
        s,
        "\n### Table 5 — stopping distance (m)\n\nRows as the seed defines them: *passive* is \
         the conventional suspension; *controlled/tuning* the air springs under NN-predictive \
         valve control tracking a fixed ride height; *controlled by tuning* the same control \
         tracking the IT2 fuzzy supervisor's desired deflection (the seed's \"tuning desired \
         signal\"); *ABS* the PID slip control, *integrated ABS* the same PID on the fuzzy \
         braking track.\n"
    );
    header(&mut s, "m");
    for r in &t.table5 {
        let _ = write!(s, "| {} |", r.configuration.label);
        for c in &r.cells {
            let _ = write!(s, " {} | {} |", ours_distance(c), seed_distance(c));
        }
        let _ = writeln!(s);
    }
    let _ = write!(s, "| *floor v0²/(2·μp·g); with drag* |");
    for (_, f) in &t.floors {
        let _ = write!(s, " {} | {} |", fmt_num(f.peak_m), fmt_num(f.strict_m));
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "\n### Table 5 — stopping time (s)\n");
    header(&mut s, "s");
    for r in &t.table5 {
        let _ = write!(s, "| {} |", r.configuration.label);
        for c in &r.cells {
            let _ = write!(s, " {} | {} |", ours_time(c), seed_time(c));
        }
        let _ = writeln!(s);
    }
    let _ = write!(s, "| *shortest time with drag* |");
    for (_, f) in &t.floors {
        let _ = write!(s, " {} | |", fmt_num(f.strict_time_s));
    }
    let _ = writeln!(s);
    // ABS requirement.
    let _ = writeln!(
        s,
        "\n### ABS check\n\nEvery ABS stop of Table 5 against the requirement: distance at most \
         {}× v0²/(2·μp·g), no wheel locked for more than {} ms above 2 m/s (total).\n",
        fmt_num(MAX_FLOOR_RATIO),
        fmt_num(MAX_LOCK_S * 1000.0)
    );
    let _ = writeln!(
        s,
        "| System | surface | distance (m) | × v0²/(2·μp·g) | longest lock (s) | mean deceleration (m/s²) | requirement |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for (c, surface, stop) in t.abs_stops() {
        let ok = stop.floor_ratio <= MAX_FLOOR_RATIO && stop.max_lock_s <= MAX_LOCK_S;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {} | {} | {} |",
            c.label,
            short_label(surface),
            fmt_num(stop.distance_m),
            stop.floor_ratio,
            fmt_num(stop.max_lock_s),
            fmt_num(stop.mean_decel_mps2),
            if ok { "met" } else { "**not met**" }
        );
    }
    let _ = writeln!(
        s,
        "\nThe driver's pedal reaches its pressure in {} s in these scenarios, and an ABS can only \
         lower the pressure the driver applies. The same ABS ({}) with the pedal applied at once:\n",
        fmt_num(t.pedal_ramp_s),
        crate::braking::TABLE5[0].label
    );
    let _ = writeln!(
        s,
        "| surface | distance (m), instant pedal | × v0²/(2·μp·g) | with the {} s ramp | longest lock (s) |",
        fmt_num(t.pedal_ramp_s)
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (surface, o) in &t.instant_pedal {
        let ramped = t
            .abs_stops()
            .find(|(c, x, _)| c.key == crate::braking::TABLE5[0].key && x == surface)
            .map_or_else(
                || "—".to_string(),
                |(_, _, st)| format!("{:.3}", st.floor_ratio),
            );
        match o.stop() {
            Some(st) => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {:.3} | {ramped} | {} |",
                    short_label(*surface),
                    fmt_num(st.distance_m),
                    st.floor_ratio,
                    fmt_num(st.max_lock_s)
                );
            }
            None => {
                let _ = writeln!(s, "| {} | n/a | — | {ramped} | — |", short_label(*surface));
            }
        }
    }
    let _ = writeln!(s, "\nNotes:\n");
    for n in &t.notes {
        let _ = writeln!(s, "- {n}");
    }
    s
}

fn tcell(c: &TCell) -> String {
    match c {
        TCell::Num(x) => fmt_num(*x),
        TCell::Text(t) => t.replace('|', "/"),
        TCell::Flag(true) => "yes".into(),
        TCell::Flag(false) => "no".into(),
        TCell::None => "—".into(),
    }
}

/// Text for a table cell: a `|` (as in `|u|`) would end the cell.
fn escape_pipes(text: &str) -> String {
    text.replace('|', "\\|")
}

/// One suspension seed table: per column, ours then the seed's.
#[must_use]
pub fn seed_table(t: &SeedTable) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## {}\n", t.title);
    let _ = writeln!(
        s,
        "Published figures: {}. *ours* beside *seed* per column; — where there is no figure.\n",
        t.source
    );
    let _ = write!(s, "| |");
    for c in &t.columns {
        let unit = if c.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", c.unit)
        };
        let _ = write!(s, " {}{unit} ours | seed |", escape_pipes(&c.name));
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "|---|{}", "---|---|".repeat(t.columns.len()));
    for r in &t.rows {
        let _ = write!(s, "| {} |", escape_pipes(&r.label));
        for k in 0..t.columns.len() {
            let o = r.ours.get(k).map_or_else(|| "—".into(), tcell);
            let p = r.seed.get(k).map_or_else(|| "—".into(), tcell);
            let _ = write!(s, " {o} | {p} |");
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "\nThe seed's ranking reproduced on our models: **{}**. Constraints satisfied in every run: **{}**.\n",
        if t.ranking_reproduced { "yes" } else { "no" },
        if t.constraints_satisfied { "yes" } else { "no" }
    );
    if !t.notes.is_empty() {
        let _ = writeln!(s, "Notes:\n");
        for n in &t.notes {
            let _ = writeln!(s, "- {n}");
        }
        let _ = writeln!(s);
    }
    s
}

// ------------------------------------------------------------------------------ document

/// Everything `chassis-report seeds` reports: the tables, as the tests check them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Results {
    /// Seed 000's braking tables.
    pub seed000: Seed000,
    /// Seed 000's car on its random road.
    pub seed000_random_road: Vec<RideRow>,
    /// The suspension tables of seeds 001–004, or why they could not be produced.
    pub suspension: Result<Vec<SeedTable>, String>,
}

/// The runs behind [`Results`], for plots.
#[derive(Debug)]
pub struct Runs {
    /// Seed 000's braking runs.
    pub braking: Vec<KeptRun>,
    /// Seed 000's random-road runs, by variant label.
    pub random_road: Vec<crate::braking::LabelledRun>,
}

/// Seed 000's random-road comparison.
#[must_use]
pub fn random_road(rows: &[RideRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Seed 000 — ride on the random road (§B)\n\nThe car of the bump scenario at its \
         speed on the seed's random road (eq 64, `configs/roads/seed000_random.toml`) for the scenario's duration. The seed shows \
         only FFT magnitudes (Figures 11–13, see the plots), so there is no published figure \
         beside ours.\n"
    );
    let _ = writeln!(
        s,
        "| Suspension | peak body acceleration (m/s²) | RMS (m/s²) | Wk-weighted RMS (m/s²) | comfort (ISO 2631) | max RMS travel (mm) | max tire-load ratio |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for r in rows {
        match &r.ours {
            Ok(x) => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    r.label,
                    fmt_num(x.peak_accel_mps2),
                    fmt_num(x.rms_accel_mps2),
                    fmt_num(x.weighted_rms_mps2),
                    x.comfort,
                    fmt_num(x.travel_rms_m * 1000.0),
                    fmt_num(x.tire_load_ratio)
                );
            }
            Err(why) => {
                let _ = writeln!(s, "| {} | {NOT_AVAILABLE}: {why} | | | | | |", r.label);
            }
        }
    }
    s
}

/// Runs every seed table in-process (seed 000's braking tables and the suspension tables of
/// seeds 001–004); returns them with the seed 000 runs (for plots).
///
/// # Errors
/// Seed 000's tables cannot be produced (a failure of the suspension tables is reported in
/// [`Results::suspension`] instead).
pub fn compute(root: &Path) -> Result<(Results, Runs), crate::Error> {
    let files = Files::new(root);
    let (seed000, braking) = crate::braking::seed000_with_runs(&files)?;
    let (seed000_random_road, random_road) = crate::braking::random_road(&files)?;
    let suspension = crate::suspension::tables::all(&crate::suspension::tables::Configs::new(root))
        .map_err(|e| relative(&e.to_string(), root));
    Ok((
        Results {
            seed000,
            seed000_random_road,
            suspension,
        },
        Runs {
            braking,
            random_road,
        },
    ))
}

/// A message with the repository root taken out of the paths it names.
#[must_use]
pub fn relative(message: &str, root: &Path) -> String {
    let Ok(abs) = root.canonicalize() else {
        return message.to_string();
    };
    let r = abs.display().to_string();
    message.replace(&format!("{r}/"), "").replace(&r, ".")
}

/// One plot of the document: file name (in the plots folder) and caption.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PlotRef {
    /// File name, e.g. `seed000_stopping_distance.png`.
    pub file: String,
    /// Caption.
    pub caption: String,
}

/// The whole `RESULTS.md`: header, seed 000's tables, the suspension tables, the plots
/// (`plots_dir` relative to the document).
#[must_use]
pub fn document(r: &Results, plots_dir: &str, plots: &[PlotRef]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Results: the seed tables on our models\n\n\
         Generated by `scripts/report` (`chassis-report seeds --out docs`); do not edit by \
         hand. Every figure below is a closed-loop run of this code in-process (plant, sensor \
         quantisation through the DBC, the control laws), the same runs the tests \
         `report/tests/braking_tables.rs` and `report/tests/results.rs` check; the seeds' \
         published figures are beside ours. Where a seed figure is physically impossible, the \
         table says so instead of matching it.\n"
    );
    let _ = writeln!(s, "{}", seed000(&r.seed000));
    let _ = writeln!(s, "{}", random_road(&r.seed000_random_road));
    match &r.suspension {
        Ok(tables) => {
            for t in tables {
                let _ = writeln!(s, "{}", seed_table(t));
            }
        }
        Err(e) => {
            let _ = writeln!(
                s,
                "## Seeds 001–004 — suspension tables\n\nNot available: {e}\n"
            );
        }
    }
    if !plots.is_empty() {
        let _ = writeln!(s, "## Plots\n");
        for p in plots {
            let _ = writeln!(
                s,
                "### {}\n\n![{}]({plots_dir}/{})\n",
                p.caption, p.caption, p.file
            );
        }
    }
    s
}
