//! The committed `docs/RESULTS.md` holds the numbers this code produces.
//!
//! - Always: seed 000's Table 4 and the passive Table 5 rows (the quick runs) are rerun and
//!   their figures must be the ones printed in the committed document.
//! - `--ignored` (run it in release, the whole seed set with the NN-predictive rows takes
//!   minutes in the dev profile): every table of a fresh run renders exactly as committed
//!   (`cargo test --release -p report --test results -- --ignored`).

use std::path::Path;

use plant::scenario::SurfaceName;
use report::braking::{Files, SURFACES, Stop, TABLE4, TABLE5, fmt_num, run_one, surface_label};
use report::markdown::{compute, document};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn committed() -> String {
    std::fs::read_to_string(root().join("docs/RESULTS.md"))
        .expect("docs/RESULTS.md is committed (scripts/report writes it)")
}

/// The cells of the first table line that starts with `| {label} |` after `heading`.
fn row_after(doc: &str, heading: &str, label: &str) -> Vec<String> {
    let start = doc
        .find(heading)
        .unwrap_or_else(|| panic!("no {heading:?} in docs/RESULTS.md"));
    let line = doc[start..]
        .lines()
        .find(|l| l.starts_with(&format!("| {label} |")))
        .unwrap_or_else(|| panic!("no row {label:?} under {heading:?}"));
    line.trim_matches('|')
        .split('|')
        .map(|c| c.trim().to_string())
        .collect()
}

fn stop(c: &report::braking::Configuration, s: SurfaceName) -> Stop {
    let r = run_one(&Files::new(root()), c, s).unwrap();
    Stop::from_summary(r.metrics.braking.as_ref().unwrap())
}

#[test]
fn committed_tables_hold_the_figures_of_a_fresh_run() {
    let doc = committed();
    // Table 4: | surface | μp seed | μs seed | μp / μs ours | distance ours | seed | time ours | seed | … |
    for s in SURFACES {
        let cells = row_after(&doc, "### Table 4", surface_label(s));
        let ours = stop(&TABLE4, s);
        assert_eq!(cells[4], fmt_num(ours.distance_m), "Table 4 {s:?} distance");
        assert_eq!(cells[6], fmt_num(ours.time_s), "Table 4 {s:?} time");
    }
    // Table 5, the passive rows: | system | per surface: ours | seed | …
    for c in TABLE5.iter().take(2) {
        let d = row_after(&doc, "### Table 5 — stopping distance", c.label);
        let t = row_after(&doc, "### Table 5 — stopping time", c.label);
        for (k, s) in SURFACES.into_iter().enumerate() {
            let ours = stop(c, s);
            assert_eq!(d[1 + 2 * k], fmt_num(ours.distance_m), "{} {s:?}", c.label);
            assert_eq!(t[1 + 2 * k], fmt_num(ours.time_s), "{} {s:?}", c.label);
        }
    }
}

#[test]
#[ignore = "the whole seed set: run in release (minutes in the dev profile)"]
fn committed_document_is_what_the_generator_produces() {
    let (results, _) = compute(root()).unwrap();
    let fresh = document(&results, "plots", &[]);
    let doc = committed();
    // Everything before the plot list (which depends on the drawing, not on the runs).
    let tables = doc.split("\n## Plots\n").next().unwrap();
    assert_eq!(fresh.trim_end(), tables.trim_end());
}
