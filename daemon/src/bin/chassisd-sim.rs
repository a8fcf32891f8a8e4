//! `chassisd-sim`: a scenario in the closed loop with the daemon's own engine, in one process
//! (no bus): the lockstep HIL run of `vecu` + `chassisd`, frame for frame, without CAN.
//!
//! Writes `truth.csv` and `metrics.json` as `vecu` does, the daemon's tick recording
//! `ticks.csv`, and `summary.json` (engine ticks, final mode, latched faults, command
//! freshness).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use chassisd::Config;
use chassisd::inproc::{self, Options};
use chassisd::telemetry::TickRecord;
use clap::Parser;
use plant::scenario::Scenario;
use plant::vecu::EcuConfig;

#[derive(Parser, Debug)]
#[command(
    name = "chassisd-sim",
    version,
    about = "A scenario in the closed loop with chassisd's engine, in one process"
)]
struct Args {
    /// Daemon configuration (configs/daemon/*.toml); its clock is taken as can-sync and its
    /// CAN interface is not used.
    #[arg(long)]
    config: PathBuf,
    /// Scenario file (configs/scenarios/*.toml).
    #[arg(long)]
    scenario: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "out/chassisd-sim")]
    out: PathBuf,
    /// Heartbeat timeout of the actuator ECU in CHASSISD_STATUS cycle times (as vecu's).
    #[arg(long, default_value_t = 5)]
    heartbeat_timeout_cycles: u32,
    /// Run the plant physically passive (no actuator), as `vecu --passive`.
    #[arg(long)]
    passive_plant: bool,
}

#[derive(serde::Serialize)]
struct Summary {
    ticks: u64,
    mode: &'static str,
    faults: Vec<&'static str>,
    commands: plant::vecu::CommandFreshness,
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("chassisd-sim: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// The daemon configuration without the check that its CAN interface exists here.
fn load_config(path: &std::path::Path) -> anyhow::Result<Config> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut table: toml::Table = text
        .parse()
        .with_context(|| format!("{}: TOML syntax", path.display()))?;
    if let Some(toml::Value::Table(can)) = table.get_mut("can") {
        can.insert("check_interface".into(), toml::Value::Boolean(false));
    }
    let text = toml::to_string(&table)?;
    Ok(Config::from_toml(&text, path)?)
}

fn real_main() -> anyhow::Result<()> {
    let args = Args::parse();
    let config = load_config(&args.config)?;
    let scenario = Scenario::load(&args.scenario)?;
    let options = Options {
        ecu: EcuConfig {
            heartbeat_timeout_cycles: args.heartbeat_timeout_cycles,
            ..EcuConfig::default()
        },
        passive_plant: args.passive_plant,
    };
    let started = std::time::Instant::now();
    let run = inproc::run(&config, &scenario, options, "chassisd in-process")?;
    let wall = started.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    std::fs::write(args.out.join("truth.csv"), &run.truth_csv)?;
    std::fs::write(
        args.out.join("metrics.json"),
        serde_json::to_string_pretty(&run.result.metrics)?,
    )?;
    let mut ticks = Vec::new();
    ticks.extend_from_slice(TickRecord::CSV_HEADER.as_bytes());
    ticks.push(b'\n');
    for r in &run.records {
        r.write_csv(&mut ticks)?;
    }
    std::fs::write(args.out.join("ticks.csv"), ticks)?;
    let summary = Summary {
        ticks: run.ticks,
        mode: run.mode.label(),
        faults: run.faults.names(),
        commands: run.commands,
    };
    std::fs::write(
        args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    eprintln!(
        "chassisd-sim: {} ({}), {} engine ticks in {wall:.2} s, mode {} at the end, faults [{}]; wrote {}",
        scenario.file.name,
        config.suspension.law.label(),
        run.ticks,
        run.mode.label(),
        run.faults.names().join(", "),
        args.out.display()
    );
    Ok(())
}
