//! `chassis-nn`: record identification data on the seed 000 air car, and train the NARX
//! networks of the NN-predictive controller (seed 000, eqs 18–23).
//!
//! ```text
//! chassis-nn record --scenario configs/scenarios/seed000_bump.toml --out data.csv \
//!     [--seconds 80] [--seed 0] [--config configs/controllers/nnpc_seed000.toml]
//! chassis-nn train --data data.csv --out weights.json \
//!     [--config configs/controllers/nnpc_seed000.toml]
//! chassis-nn eval --scenario configs/scenarios/seed000_bump.toml \
//!     [--config configs/controllers/nnpc_seed000.toml] [--trace trace.csv]
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use std::fmt::Write as _;

use plant::scenario::{ControlLaw, Passive, RunMetrics, Runner, Scenario, SensorFrames, run};
use report::nn::{NnAirLaw, Recording, load_controller_file, record, save_weights, train};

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
    /// Run a scenario passive (conventional springs), with closed valves and with the
    /// NN-predictive law; print the ride and travel figures.
    Eval {
        /// Scenario file (an air-spring car).
        #[arg(long)]
        scenario: PathBuf,
        /// Controller file.
        #[arg(long, default_value = "configs/controllers/nnpc_seed000.toml")]
        config: PathBuf,
        /// Write the law's per-sample deflection, track, command and cost as CSV.
        #[arg(long)]
        trace: Option<PathBuf>,
    },
}

fn print_metrics(name: &str, m: &RunMetrics) {
    let peak: Vec<String> = m
        .corners
        .iter()
        .map(|c| format!("{:.4}", c.travel_peak_m))
        .collect();
    let rms: Vec<String> = m
        .corners
        .iter()
        .map(|c| format!("{:.4}", c.travel_rms_m))
        .collect();
    println!(
        "{name:<30} {:>8.3} {:>8.3} {:>8.3}   [{}]   [{}]",
        m.ride.peak_accel_mps2,
        m.ride.rms_accel_mps2,
        m.ride.weighted_rms_mps2,
        peak.join(" "),
        rms.join(" ")
    );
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
        Command::Eval {
            scenario,
            config,
            trace,
        } => {
            let sc = Scenario::load(&scenario)?;
            let mut conv = sc.clone();
            conv.file.conventional_springs = true;
            println!(
                "{:<30} {:>8} {:>8} {:>8}   travel peak FL FR RL RR, m   travel RMS, m",
                "", "peak a", "RMS a", "Wk RMS"
            );
            print_metrics(
                "passive (conventional springs)",
                &run(&conv, &mut Passive)?.metrics,
            );
            print_metrics(
                "air springs, valves closed",
                &run(&sc, &mut Passive)?.metrics,
            );
            let mut law = NnAirLaw::from_config(&config, &sc)?;
            let mut runner = Runner::new(&sc, false)?;
            let mut frames = SensorFrames::default();
            let mut csv = String::from("t_s,corner,d_m,r_m,u,cost,iterations,predicted_end_m\n");
            let ratio = (law.sample_period_s() / runner.dt()).round() as usize;
            while !runner.done() {
                runner.sense(&mut frames);
                let cmd = law.step(runner.time(), &frames, runner.dt());
                if runner.tick().is_multiple_of(ratio) {
                    let r = law.last_reference();
                    for (c, o) in law.last_outputs().iter().enumerate() {
                        let d = law.predicted_track(c).first().copied().unwrap_or(0.0);
                        let _ = writeln!(
                            csv,
                            "{},{},{},{},{},{},{},{}",
                            runner.time(),
                            c,
                            d,
                            r[c],
                            o.u,
                            o.cost,
                            o.iterations,
                            o.predicted_end
                        );
                    }
                }
                runner.apply(&cmd);
                runner.advance();
            }
            let result = runner.finish(law.name())?;
            print_metrics("air springs, NN predictive", &result.metrics);
            if let Some(p) = trace {
                std::fs::write(&p, csv).with_context(|| format!("cannot write {}", p.display()))?;
            }
        }
    }
    Ok(())
}
