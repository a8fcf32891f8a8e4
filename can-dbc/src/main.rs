//! `chassis-can`: the rig engineer's tool for the chassis bus.
//!
//! - `busload`: worst-case bus load of the DBC's message set at a bitrate.
//! - `decode`: a `candump -l`/`-L` log decoded with the DBC, with the E2E verdict (CRC,
//!   counter) of every frame — what `cantools decode` cannot tell.
//! - `dbc`: prints the DBC the tool was built with.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use chassis_can::busload::{self, BUDGET};
use chassis_can::candump::parse_line;
use chassis_can::e2e::{CounterStatus, E2eConfig, inspect};

/// The timeout `decode` judges counters with, in cycle times: chassisd's default (the DBC's
/// top comment, rule 6).
const RECEIVER_TIMEOUT_CYCLES: u32 = 3;
use chassis_can::{DBC_TEXT, messages};
use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "chassis-can",
    version,
    about = "Chassis CAN bus tool: bus load and E2E-checked log decoding"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Worst-case bus load of the DBC message set (55 + 10·n bits per frame).
    Busload {
        /// Bitrate in bit/s [default: the DBC's Baudrate attribute].
        #[arg(long)]
        bitrate: Option<u32>,
        /// Override a message's cycle time, e.g. `--cycle BODY_IMU=1`. Repeatable.
        #[arg(long = "cycle", value_name = "MESSAGE=MS")]
        cycles: Vec<String>,
    },
    /// Decode a candump log (`candump -l` file or `candump -L` output; `-` for stdin).
    ///
    /// Each frame's counter is judged as chassisd's receiver judges it (the DBC's top comment,
    /// rules 4 to 6, with the defaults): 1 or 2 ahead of the last valid frame of the message is
    /// valid (`ok`, `lost(1)`), 0 is a `repeat`, more a `jump`; an invalid frame never moves
    /// the reference, and a message with no valid frame for 3 cycle times (on the log's
    /// timestamps) starts again (`initial`).
    Decode {
        /// The log file.
        log: PathBuf,
        /// Write CSV, one row per signal: frame,time_s,iface,id,message,crc,counter,counter_status,e2e,signal,value,unit
        #[arg(long)]
        csv: bool,
        /// Exit with status 1 if any frame is not E2E-valid or any line is unreadable.
        #[arg(long)]
        strict: bool,
        /// Only print the summary.
        #[arg(long)]
        summary: bool,
    },
    /// Print the DBC this tool was built from.
    Dbc,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Busload { bitrate, cycles } => run_busload(bitrate, &cycles),
        Command::Decode {
            log,
            csv,
            strict,
            summary,
        } => run_decode(&log, csv, strict, summary),
        Command::Dbc => {
            print!("{DBC_TEXT}");
            Ok(ExitCode::SUCCESS)
        }
    };
    match result {
        Ok(code) => code,
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            // The reader went away (e.g. `| head`): not an error of ours.
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("chassis-can: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run_busload(bitrate: Option<u32>, cycles: &[String]) -> anyhow::Result<ExitCode> {
    let bitrate = bitrate.unwrap_or(messages::DEFAULT_BITRATE);
    if !(10_000..=1_000_000).contains(&bitrate) {
        bail!("--bitrate {bitrate} is outside the classic CAN range 10000..=1000000 bit/s");
    }
    let mut overrides: HashMap<String, f64> = HashMap::new();
    for c in cycles {
        let (name, ms) = c
            .split_once('=')
            .with_context(|| format!("--cycle {c:?}: expected MESSAGE=MS"))?;
        if messages::by_name(name).is_none() {
            bail!("--cycle {c:?}: no message named {name:?} in the DBC");
        }
        let ms: f64 = ms
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v > 0.0)
            .with_context(|| {
                format!("--cycle {c:?}: cycle time must be a positive number of ms")
            })?;
        overrides.insert(name.to_string(), ms);
    }
    let load = busload::bus_load(messages::ALL, bitrate, |d| overrides.get(d.name).copied());
    println!(
        "Bus load at {bitrate} bit/s, classic CAN, 11-bit IDs, worst-case stuffing (55 + 10*n bits per frame)"
    );
    println!(
        "{:<6} {:<20} {:<9} {:>3} {:>8} {:>5} {:>9} {:>7}",
        "ID", "message", "sender", "DLC", "cycle ms", "bits", "kbit/s", "share"
    );
    for m in &load.messages {
        println!(
            "{:<6} {:<20} {:<9} {:>3} {:>8} {:>5} {:>9.2} {:>6.2}%",
            format!("{:#05x}", m.def.id),
            m.def.name,
            m.def.sender,
            m.def.dlc,
            m.cycle_time_ms,
            m.frame_bits,
            m.bits_per_second / 1000.0,
            100.0 * m.bits_per_second / f64::from(bitrate)
        );
    }
    let verdict = if load.within_budget() {
        "OK"
    } else {
        "OVER BUDGET"
    };
    println!(
        "{:<6} {:<20} {:<9} {:>3} {:>8} {:>5} {:>9.2} {:>6.2}%  (budget {:.0}%: {verdict})",
        "total",
        "",
        "",
        "",
        "",
        "",
        load.total_bits_per_second / 1000.0,
        100.0 * load.utilisation(),
        BUDGET * 100.0
    );
    Ok(if load.within_budget() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[derive(Default)]
struct Summary {
    frames: u64,
    valid: u64,
    crc_errors: u64,
    repeats: u64,
    jumps: u64,
    /// Frames missing before a valid one (its counter 2 ahead: one lost).
    lost: u64,
    wrong_length: u64,
    unknown: u64,
    unprotected: u64,
    error_frames: u64,
    unreadable: u64,
}

fn run_decode(
    log: &PathBuf,
    csv: bool,
    strict: bool,
    summary_only: bool,
) -> anyhow::Result<ExitCode> {
    let reader: Box<dyn BufRead> = if log.as_os_str() == "-" {
        Box::new(BufReader::new(std::io::stdin()))
    } else {
        let f = std::fs::File::open(log)
            .with_context(|| format!("cannot open candump log {}", log.display()))?;
        Box::new(BufReader::new(f))
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    if csv && !summary_only {
        writeln!(
            out,
            "frame,time_s,iface,id,message,crc,counter,counter_status,e2e,signal,value,unit"
        )?;
    }
    // The counter is judged as chassisd's receiver judges it (the DBC's rules 4 to 6 with their
    // defaults), on the log's timestamps: the reference moves only with an accepted frame, and
    // is cleared when no frame was accepted for the timeout.
    let mut last: HashMap<(String, u32), (u8, f64)> = HashMap::new();
    let mut s = Summary::default();
    for (lineno, bytes) in reader.split(b'\n').enumerate() {
        let bytes = bytes.with_context(|| format!("reading {}", log.display()))?;
        // A line that is not UTF-8 is one unreadable line, not the end of the log.
        let line = match String::from_utf8(bytes) {
            Ok(l) => l,
            Err(e) => {
                s.unreadable += 1;
                let shown = shown_line(&String::from_utf8_lossy(e.as_bytes()));
                eprintln!(
                    "{}:{}: unreadable line (not UTF-8): {shown}",
                    log.display(),
                    lineno + 1
                );
                continue;
            }
        };
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let frame = match parse_line(line) {
            Ok(f) => f,
            Err(e) => {
                s.unreadable += 1;
                eprintln!(
                    "{}:{}: unreadable line ({e}): {}",
                    log.display(),
                    lineno + 1,
                    shown_line(line)
                );
                continue;
            }
        };
        s.frames += 1;
        if frame.error_frame {
            s.error_frames += 1;
            if !summary_only && !csv {
                writeln!(
                    out,
                    "{:.6} {} error frame class {:#x}",
                    frame.time_s, frame.iface, frame.id
                )?;
            }
            continue;
        }
        let def = (!frame.extended && !frame.fd && !frame.remote)
            .then(|| messages::by_id(frame.id))
            .flatten();
        let Some(def) = def else {
            s.unknown += 1;
            if !summary_only {
                if csv {
                    writeln!(
                        out,
                        "{},{:.6},{},{:#05x},,,,,unknown,,,",
                        s.frames - 1,
                        frame.time_s,
                        frame.iface,
                        frame.id
                    )?;
                } else {
                    writeln!(
                        out,
                        "{:.6} {} {:#05x} unknown message",
                        frame.time_s, frame.iface, frame.id
                    )?;
                }
            }
            continue;
        };
        let payload = frame.payload();
        if payload.len() != usize::from(def.dlc) {
            s.wrong_length += 1;
            if !summary_only {
                if csv {
                    writeln!(
                        out,
                        "{},{:.6},{},{:#05x},{},,,,wrong_length,,,",
                        s.frames - 1,
                        frame.time_s,
                        frame.iface,
                        def.id,
                        def.name
                    )?;
                } else {
                    writeln!(
                        out,
                        "{:.6} {} {:#05x} {} INVALID length {} (DBC {})",
                        frame.time_s,
                        frame.iface,
                        def.id,
                        def.name,
                        payload.len(),
                        def.dlc
                    )?;
                }
            }
            continue;
        }
        let (crc_txt, counter_txt, counter_val, valid) = match def.e2e {
            None => {
                s.unprotected += 1;
                ("none".to_string(), "none".to_string(), String::new(), true)
            }
            Some(e2e) => {
                let (crc_ok, rx, comp, counter) = inspect(&e2e, payload);
                let key = (frame.iface.to_string(), frame.id);
                let status = if crc_ok {
                    let rules = E2eConfig::for_message(def, RECEIVER_TIMEOUT_CYCLES);
                    #[allow(clippy::cast_precision_loss)]
                    let timeout_s = rules.timeout_ns as f64 / 1e9;
                    let reference = last
                        .get(&key)
                        .filter(|(_, t)| frame.time_s - t <= timeout_s)
                        .map(|(c, _)| *c);
                    let st = CounterStatus::classify(
                        reference,
                        counter,
                        e2e.counter_modulus(),
                        rules.max_delta_counter,
                    );
                    if st.accepted() {
                        last.insert(key, (counter, frame.time_s));
                    }
                    Some(st)
                } else {
                    None
                };
                let counter_txt = match status {
                    None => "unchecked".to_string(),
                    Some(CounterStatus::Initial) => "initial".to_string(),
                    Some(CounterStatus::Ok { lost: 0 }) => "ok".to_string(),
                    Some(CounterStatus::Ok { lost }) => {
                        s.lost += u64::from(lost);
                        format!("lost({lost})")
                    }
                    Some(CounterStatus::Repeated) => "repeat".to_string(),
                    Some(CounterStatus::Jump { delta }) => format!("jump({delta})"),
                };
                let valid = crc_ok && status.is_some_and(CounterStatus::accepted);
                if !crc_ok {
                    s.crc_errors += 1;
                } else if status == Some(CounterStatus::Repeated) {
                    s.repeats += 1;
                } else if !valid {
                    s.jumps += 1;
                }
                let crc_txt = if crc_ok {
                    "ok".to_string()
                } else {
                    format!("bad(0x{rx:02x}!=0x{comp:02x})")
                };
                (crc_txt, counter_txt, counter.to_string(), valid)
            }
        };
        if valid {
            s.valid += 1;
        }
        if summary_only {
            continue;
        }
        let mut data = [0u8; 8];
        data[..payload.len()].copy_from_slice(payload);
        let e2e_txt = if valid { "valid" } else { "INVALID" };
        if csv {
            for sig in def.signals.iter().filter(|sig| !def.is_e2e_signal(sig)) {
                writeln!(
                    out,
                    "{},{:.6},{},{:#05x},{},{},{},{},{},{},{},{}",
                    s.frames - 1,
                    frame.time_s,
                    frame.iface,
                    def.id,
                    def.name,
                    crc_txt,
                    counter_val,
                    counter_txt,
                    if valid { "valid" } else { "invalid" },
                    sig.name,
                    sig.physical(&data),
                    sig.unit
                )?;
            }
        } else {
            write!(
                out,
                "{:.6} {} {:#05x} {:<18} crc={} counter={}:{} e2e={} |",
                frame.time_s,
                frame.iface,
                def.id,
                def.name,
                crc_txt,
                counter_val,
                counter_txt,
                e2e_txt
            )?;
            for sig in def.signals.iter().filter(|sig| !def.is_e2e_signal(sig)) {
                let v = sig.physical(&data);
                match sig.choice(sig.raw_bits(&data)) {
                    Some(label) if sig.size > 1 => write!(out, " {}={}", sig.name, label)?,
                    _ => write!(
                        out,
                        " {}={}{}",
                        sig.name,
                        v,
                        if sig.unit.is_empty() {
                            String::new()
                        } else {
                            format!(" {}", sig.unit)
                        }
                    )?,
                }
                if !sig.in_range(v) {
                    write!(out, "(OUT OF RANGE)")?;
                }
            }
            writeln!(out)?;
        }
    }
    out.flush()?;
    let invalid = s.frames - s.valid - s.error_frames;
    let text = format!(
        "{} frames: {} E2E-valid, {} invalid ({} CRC errors, {} counter repeats, {} counter jumps, {} wrong length, {} unknown ID), {} unprotected, {} error frames, {} unreadable lines, {} frames lost before valid ones",
        s.frames,
        s.valid,
        invalid,
        s.crc_errors,
        s.repeats,
        s.jumps,
        s.wrong_length,
        s.unknown,
        s.unprotected,
        s.error_frames,
        s.unreadable,
        s.lost
    );
    if csv {
        eprintln!("{text}");
    } else {
        writeln!(std::io::stdout(), "{text}")?;
    }
    if s.frames == 0 {
        // Nothing decoded is never a success: an empty file, or not a candump log at all.
        eprintln!(
            "chassis-can decode: no CAN frame in {} ({} unreadable lines)",
            log.display(),
            s.unreadable
        );
        return Ok(ExitCode::from(1));
    }
    Ok(if strict && (invalid > 0 || s.unreadable > 0) {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// A log line as an error message shows it: control bytes escaped, at most 120 characters.
fn shown_line(line: &str) -> String {
    const MAX: usize = 120;
    let escaped: String = line.chars().flat_map(char::escape_default).collect();
    if escaped.chars().count() > MAX {
        let cut: String = escaped.chars().take(MAX).collect();
        format!("{cut}… ({} bytes in all)", line.len())
    } else {
        escaped
    }
}
