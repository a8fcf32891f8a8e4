//! `chassis-nn`: record identification data on the seed 000 air car, and train the NARX
//! networks of the NN-predictive controller (seed 000, eqs 18–23).
//!
//! ```text
//! chassis-nn record --scenario configs/scenarios/seed000_bump.toml --out data.csv \
//!     [--seconds 80] [--seed 0] [--config configs/controllers/nnpc_seed000.toml]
//! chassis-nn train --data data.csv --out weights.json \
//!     [--config configs/controllers/nnpc_seed000.toml]
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use plant::scenario::Scenario;
use report::nn::{Recording, load_controller_file, record, save_weights, train};

#[derive(Debug, Parser)]
#[command(
    about = "Identification data and NARX training for the NN-predictive air-suspension controller"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Excite the air valves on a scenario's car and write (u, y) samples as CSV.
    Record {
        /// Scenario file (an air-spring car).
        #[arg(long)]
        scenario: PathBuf,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
        /// Recorded time, s (in episodes of the scenario's duration).
        #[arg(long, default_value_t = 80.0)]
        seconds: f64,
        /// Seed of the excitation.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Controller file (sample period and excitation).
        #[arg(long, default_value = "configs/controllers/nnpc_seed000.toml")]
        config: PathBuf,
    },
    /// Train one NARX network per corner on a recording (Levenberg–Marquardt).
    Train {
        /// Recording CSV.
        #[arg(long)]
        data: PathBuf,
        /// Output weights (JSON).
        #[arg(long)]
        out: PathBuf,
        /// Controller file (training settings).
        #[arg(long, default_value = "configs/controllers/nnpc_seed000.toml")]
        config: PathBuf,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Record {
            scenario,
            out,
            seconds,
            seed,
            config,
        } => {
            let cfg = load_controller_file(&config)?;
            let sc = Scenario::load(&scenario)?;
            let rec = record(&sc, &cfg, seconds, seed)?;
            std::fs::write(&out, rec.to_csv())
                .with_context(|| format!("cannot write {}", out.display()))?;
            println!(
                "{}: {} samples at {} s",
                out.display(),
                rec.rows.len(),
                rec.sample_period_s
            );
        }
        Command::Train { data, out, config } => {
            let cfg = load_controller_file(&config)?;
            let rec = Recording::load(&data)?;
            if (rec.sample_period_s - cfg.sample_period_s).abs() > 1e-12 {
                bail!(
                    "{} was recorded at {} s but {} sets sample_period_s = {} s",
                    data.display(),
                    rec.sample_period_s,
                    config.display(),
                    cfg.sample_period_s
                );
            }
            let w = train(&rec, &cfg.training)?;
            save_weights(&out, &w)?;
            println!("corner  training NMSE  validation NMSE  persistence NMSE  epochs  stop");
            for c in &w.corners {
                println!(
                    "{:<6}  {:>13.3e}  {:>15.3e}  {:>16.3e}  {:>6}  {:?}",
                    c.corner,
                    c.training_nmse,
                    c.validation_nmse,
                    c.persistence_validation_nmse,
                    c.epochs,
                    c.stop
                );
            }
            let worst = w
                .corners
                .iter()
                .map(|c| c.validation_nmse)
                .fold(0.0, f64::max);
            println!("validation NMSE (worst corner): {worst:.3e}");
            println!("{}", out.display());
        }
    }
    Ok(())
}
