//! `chassisd`: run the controller daemon, check a configuration, or show a running daemon's
//! status.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use chassisd::config::{LogFormat, Plan};
use chassisd::{Config, EX_CONFIG, Shutdown};
use clap::{Parser, Subcommand};
use tracing_subscriber::layer::Layered;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer, Registry, reload};

#[derive(Parser, Debug)]
#[command(version, about = "Real-time chassis controller daemon over SocketCAN")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the daemon with this configuration.
    Run {
        /// Configuration file (TOML).
        config: PathBuf,
    },
    /// Validate a configuration and print the plan: messages, rates, bus load.
    CheckConfig {
        /// Configuration file (TOML).
        config: PathBuf,
    },
    /// Show a running daemon's status.
    Status {
        /// Status socket (default: the one in the configuration, else the systemd default).
        #[arg(long)]
        socket: Option<PathBuf>,
        /// Take the socket path from this configuration.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print the raw JSON document.
        #[arg(long)]
        json: bool,
    },
}

/// Default status socket of the systemd unit (`RuntimeDirectory=chassisd`).
const DEFAULT_SOCKET: &str = "/run/chassisd/status.sock";

type Filter = reload::Layer<EnvFilter, Registry>;
type BoxedLayer = Box<dyn Layer<Layered<Filter, Registry>> + Send + Sync>;

fn filter(level: &str) -> EnvFilter {
    EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new(level))
        .unwrap_or_else(|_| EnvFilter::new("info"))
}

fn fmt_layer(format: LogFormat) -> BoxedLayer {
    // Under journald (JOURNAL_STREAM set) the journal adds timestamps; no colours off a tty.
    let journald = std::env::var_os("JOURNAL_STREAM").is_some();
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    match format {
        LogFormat::Json => tracing_subscriber::fmt::layer()
            .json()
            .with_writer(std::io::stderr)
            .boxed(),
        LogFormat::Text if journald => tracing_subscriber::fmt::layer()
            .without_time()
            .with_ansi(false)
            .with_writer(std::io::stderr)
            .boxed(),
        LogFormat::Text => tracing_subscriber::fmt::layer()
            .with_ansi(tty)
            .with_writer(std::io::stderr)
            .boxed(),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Tracing first (text, RUST_LOG or info); the configuration may change it afterwards.
    let (filter_layer, filter_handle) = reload::Layer::new(filter("info"));
    let (fmt, fmt_handle) = reload::Layer::new(fmt_layer(LogFormat::Text));
    tracing_subscriber::registry()
        .with(filter_layer)
        .with(fmt)
        .init();

    match cli.command {
        Command::CheckConfig { config } => match Config::load(&config) {
            Ok(c) => {
                println!("{}", Plan(&c));
                ExitCode::SUCCESS
            }
            Err(e) => config_error(&e),
        },
        Command::Run { config } => {
            // The stop signals first: from here on SIGTERM always ends with the safe set.
            let shutdown = match Shutdown::with_signals() {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("chassisd: cannot install the signal handlers: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let c = match Config::load(&config) {
                Ok(c) => c,
                Err(e) => return config_error(&e),
            };
            let _ = filter_handle.reload(filter(&c.logging.level));
            let _ = fmt_handle.reload(fmt_layer(c.logging.format));
            match chassisd::run(c, shutdown) {
                Ok(_) => ExitCode::SUCCESS,
                Err(e) => {
                    tracing::error!("{e}");
                    ExitCode::from(e.exit_code())
                }
            }
        }
        Command::Status {
            socket,
            config,
            json,
        } => match status(socket, config, json) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("chassisd status: {e:#}");
                ExitCode::FAILURE
            }
        },
    }
}

fn config_error(e: &chassisd::ConfigError) -> ExitCode {
    // One line, naming the key and what is allowed.
    eprintln!("chassisd: configuration error: {e}");
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    ExitCode::from(EX_CONFIG as u8)
}

fn status(socket: Option<PathBuf>, config: Option<PathBuf>, json: bool) -> anyhow::Result<()> {
    let path = match (socket, config) {
        (Some(s), _) => s,
        (None, Some(c)) => Config::load(&c)?
            .telemetry
            .status_socket
            .context("the configuration has no telemetry.status_socket")?,
        (None, None) => PathBuf::from(DEFAULT_SOCKET),
    };
    let doc = chassisd::status::query(&path)
        .with_context(|| format!("cannot read the status from {}", path.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("{}", doc.render());
    }
    Ok(())
}
