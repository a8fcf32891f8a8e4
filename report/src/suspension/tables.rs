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

use super::{PidLoop, build_law, read_table, typed};
use crate::Error;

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

mod seed001;
mod seed002;
mod seed003;
mod seed004;

pub use seed001::seed001;
pub use seed002::seed002;
pub use seed003::seed003;
pub use seed004::seed004;

/// All four tables, seed order.
///
/// # Errors
/// The first table that fails.
pub fn all(c: &Configs) -> Result<Vec<SeedTable>, Error> {
    Ok(vec![seed001(c)?, seed002(c)?, seed003(c)?, seed004(c)?])
}
