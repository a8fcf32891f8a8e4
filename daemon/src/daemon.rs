//! The daemon around the loop: opens the bus, starts the real-time thread, and runs everything
//! that is not real time on tokio: signals, systemd notify and watchdog, the status socket,
//! log and recording draining, bus-off restarts. tokio never paces the loop.

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use chassis_can::messages::Mode;
use tokio::io::AsyncWriteExt;

use crate::Error;
use crate::clock::{Clock, MonotonicClock};
use crate::config::Config;
use crate::engine::Engine;
use crate::io::{SocketCanTransport, Transport};
use crate::rt::{LoopIo, RingSink, RtReport, apply_realtime, run_loop};
use crate::status::{StaticInfo, StatusDoc};
use crate::telemetry::{Event, Faults, Reason, Shared, Snapshot, TickRecord};

/// The signals that stop the daemon with the safe command set. SIGHUP and SIGQUIT too: their
/// default actions would end the process with the actuators still commanded.
pub const STOP_SIGNALS: [i32; 4] = [
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGHUP,
    signal_hook::consts::SIGQUIT,
];

/// Asks a running daemon to stop (the safe command set, then exit). Clones share the request.
#[derive(Debug, Clone, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
    /// The signal that asked, 0 for none.
    signal: Arc<AtomicUsize>,
    /// [`LOOP_NOT_STARTED`], [`LOOP_RUNNING`] or [`LOOP_ENDED`].
    loop_state: Arc<AtomicU8>,
}

/// The control loop has not started: nothing was sent, a process end is safe.
const LOOP_NOT_STARTED: u8 = 0;
/// The control loop runs: only it may end the run, after the safe set.
const LOOP_RUNNING: u8 = 1;
/// The control loop sent the safe set and ended.
const LOOP_ENDED: u8 = 2;

impl Shutdown {
    /// A handle that only [`Shutdown::trigger`] sets (for tests and embedding).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Also listens for the [`STOP_SIGNALS`], from this call on: the first one triggers the
    /// shutdown; a later one exits the process at once ([`SECOND_SIGNAL_EXIT`]) unless the
    /// control loop is still running — then the loop's own shutdown sequence (the safe set for
    /// a few ticks) is never cut short, even by a burst of signals.
    ///
    /// The handlers set the flag the control loop itself polls, so the safe command set goes
    /// out whatever the rest of the daemon is doing — even if it failed to start.
    ///
    /// # Errors
    /// A handler cannot be installed.
    pub fn with_signals() -> std::io::Result<Self> {
        let this = Self::default();
        for sig in STOP_SIGNALS {
            // Runs before the flag below is set: only a signal after the first one exits.
            let requested = Arc::clone(&this.flag);
            let state = Arc::clone(&this.loop_state);
            #[allow(unsafe_code)]
            // SAFETY: the action only loads atomics, and calls write(2) and _exit(2), which
            // are async-signal-safe; it allocates nothing and takes no lock.
            unsafe {
                signal_hook::low_level::register(sig, move || {
                    if requested.load(Ordering::SeqCst)
                        && state.load(Ordering::SeqCst) != LOOP_RUNNING
                    {
                        exit_at_once();
                    }
                })?;
            }
            #[allow(clippy::cast_sign_loss)]
            signal_hook::flag::register_usize(sig, Arc::clone(&this.signal), sig as usize)?;
            signal_hook::flag::register(sig, Arc::clone(&this.flag))?;
        }
        Ok(this)
    }

    /// Requests the shutdown sequence.
    pub fn trigger(&self) {
        self.flag.store(true, Ordering::Release);
    }

    /// True once requested.
    #[must_use]
    pub fn is_triggered(&self) -> bool {
        self.flag.load(Ordering::Acquire)
    }

    /// The name of the signal that requested the shutdown, if one did.
    #[must_use]
    pub fn signal_name(&self) -> Option<&'static str> {
        #[allow(clippy::cast_possible_truncation, clippy::cast_possible_wrap)]
        let sig = self.signal.load(Ordering::Acquire) as i32;
        (sig != 0).then(|| signal_hook::low_level::signal_name(sig).unwrap_or("a signal"))
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Summary {
    /// Ticks run.
    pub ticks: u64,
    /// Deadline overruns.
    pub overruns: u64,
    /// Mode at the end (SafeStop after a shutdown).
    pub mode: Mode,
    /// Latched faults.
    pub faults: Faults,
}

/// Runs the daemon on the configured SocketCAN interface until `shutdown` is triggered;
/// returns after the safe command set went out.
///
/// # Errors
/// The interface cannot be opened, the loop thread cannot start, or the status socket cannot
/// be bound.
pub fn run(config: Config, shutdown: Shutdown) -> Result<Summary, Error> {
    let transport =
        SocketCanTransport::open(&config.can.interface).map_err(|source| Error::Can {
            interface: config.can.interface.clone(),
            source,
        })?;
    tracing::info!(
        interface = %config.can.interface,
        rate_hz = config.timing.rate_hz,
        clock = config.timing.clock.label(),
        "CAN socket open (kernel filters on the input IDs, error frames and receive timestamps on)"
    );
    run_with(config, transport, MonotonicClock, shutdown)
}

/// [`run`] with any transport and clock (the tests' in-memory transport, a manual clock).
///
/// Everything that can fail at start (the status socket, the recording file, the threads) is
/// set up before the control loop starts: a failure returns before anything is sent.
///
/// # Errors
/// As [`run`].
pub fn run_with<T, C>(
    config: Config,
    transport: T,
    clock: C,
    shutdown: Shutdown,
) -> Result<Summary, Error>
where
    T: Transport + Send + 'static,
    C: Clock + 'static,
{
    shutdown
        .loop_state
        .store(LOOP_NOT_STARTED, Ordering::SeqCst);
    let mut engine = Engine::new(&config)?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(Error::Runtime)?;
    let status = match &config.telemetry.status_socket {
        Some(path) => Some(bind_status(path, &runtime)?),
        None => None,
    };
    let record = match &config.telemetry.record_file {
        Some(path) => Some(create_record(path)?),
        None => None,
    };

    let (ev_tx, ev_rx) = rtrb::RingBuffer::<Event>::new(4096);
    let (snap_tx, snap_rx) = rtrb::RingBuffer::<Snapshot>::new(4);
    let (rec_tx, rec_rx) = match &record {
        Some(_) => {
            let (p, c) = rtrb::RingBuffer::<TickRecord>::new(config.telemetry.record_capacity);
            (Some(p), Some(c))
        }
        None => (None, None),
    };
    let shared = Arc::new(Shared::default());
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let snapshot_every =
        ((f64::from(config.timing.rate_hz) / config.telemetry.snapshot_hz).round() as u64).max(1);
    let mut io = LoopIo {
        sink: RingSink::new(ev_tx, rec_tx),
        snapshots: Some(snap_tx),
        snapshot_every,
        shared: Arc::clone(&shared),
        stop: Arc::clone(&shutdown.flag),
        sync_timeout_ns: config.timing.sync_timeout_ns,
    };
    let recorder = match (rec_rx, record) {
        (Some(c), Some((file, path))) => Some(start_recorder(c, file, path, Arc::clone(&shared))?),
        _ => None,
    };
    let rt_cfg = config.timing.realtime;
    let mode = config.timing.clock;
    let (report_tx, report_rx) = std::sync::mpsc::sync_channel::<RtReport>(1);
    let loop_state = Arc::clone(&shutdown.loop_state);
    let rt_thread = std::thread::Builder::new()
        .name("chassisd-rt".into())
        .spawn(move || {
            // Even if the loop panics, the supervising side must learn that it ended (and a
            // second signal may then end the process).
            struct Finished(Arc<Shared>, Arc<AtomicU8>);
            impl Drop for Finished {
                fn drop(&mut self) {
                    self.1.store(LOOP_ENDED, Ordering::SeqCst);
                    self.0.finished.store(true, Ordering::Release);
                }
            }
            loop_state.store(LOOP_RUNNING, Ordering::SeqCst);
            let _finished = Finished(Arc::clone(&io.shared), loop_state);
            let report = apply_realtime(&rt_cfg);
            let _ = report_tx.send(report);
            let mut transport = transport;
            run_loop(&mut engine, &mut transport, &clock, mode, &mut io);
            (
                engine.ticks(),
                engine.overruns(),
                engine.mode(),
                engine.faults(),
            )
        });
    let rt_thread = match rt_thread {
        Ok(t) => t,
        Err(e) => {
            // The recorder thread ends once it sees the loop finished.
            shared.finished.store(true, Ordering::Release);
            return Err(Error::Thread(e));
        }
    };
    let report = report_rx.recv().unwrap_or_default();
    let problems = report.problems();
    if problems.is_empty() {
        if rt_cfg.enabled {
            tracing::info!(
                priority = rt_cfg.priority,
                cpu = ?rt_cfg.cpu,
                mlockall = rt_cfg.lock_memory,
                "real-time loop thread: SCHED_FIFO granted"
            );
        }
    } else {
        tracing::warn!(
            "real-time set-up NOT fully granted, the loop runs anyway and its timing will \
             suffer: {} (run as root or give the service LimitRTPRIO/LimitMEMLOCK)",
            problems.join("; ")
        );
    }

    let info = StaticInfo {
        interface: config.can.interface.clone(),
        rate_hz: config.timing.rate_hz,
        clock: config.timing.clock.label(),
        realtime_problems: problems,
    };
    runtime.block_on(supervise(
        &config,
        info,
        shared,
        &shutdown,
        Channels {
            events: ev_rx,
            snapshots: snap_rx,
        },
        status,
        recorder,
    ));
    let (ticks, overruns, mode, faults) = rt_thread
        .join()
        .map_err(|_| Error::Internal("the loop thread panicked"))?;
    tracing::info!(ticks, overruns, mode = mode.label(), "stopped");
    Ok(Summary {
        ticks,
        overruns,
        mode,
        faults,
    })
}

/// What the loop thread hands to the supervising side.
struct Channels {
    events: rtrb::Consumer<Event>,
    snapshots: rtrb::Consumer<Snapshot>,
}

/// Binds the status socket, making its directory if it is missing (as systemd's
/// `RuntimeDirectory=` would).
fn bind_status(
    path: &std::path::Path,
    runtime: &tokio::runtime::Runtime,
) -> Result<tokio::net::UnixListener, Error> {
    let err = |source| Error::Status {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    // A socket left by an earlier run; anything else at that path is not ours to remove.
    if std::fs::symlink_metadata(path)
        .is_ok_and(|m| std::os::unix::fs::FileTypeExt::is_socket(&m.file_type()))
    {
        let _ = std::fs::remove_file(path);
    }
    let listener = std::os::unix::net::UnixListener::bind(path).map_err(err)?;
    listener.set_nonblocking(true).map_err(err)?;
    let _guard = runtime.enter();
    let listener = tokio::net::UnixListener::from_std(listener).map_err(err)?;
    tracing::info!(path = %path.display(), "status endpoint listening");
    Ok(listener)
}

/// Creates (truncates) the tick recording file.
fn create_record(path: &std::path::Path) -> Result<(std::fs::File, PathBuf), Error> {
    let file = std::fs::File::create(path).map_err(|source| Error::Record {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((file, path.to_path_buf()))
}

/// The supervising side, on tokio: logs the loop's events, serves the status socket, talks to
/// systemd, until the loop has finished. Nothing here can stop the loop from ending safely:
/// the stop signals set the loop's own flag.
async fn supervise(
    config: &Config,
    info: StaticInfo,
    shared: Arc<Shared>,
    shutdown: &Shutdown,
    mut channels: Channels,
    status: Option<tokio::net::UnixListener>,
    recorder: Option<std::thread::JoinHandle<()>>,
) {
    let latest: Arc<Mutex<Option<Snapshot>>> = Arc::new(Mutex::new(None));
    let status_task = status.map(|l| tokio::spawn(status_server(l, Arc::clone(&latest), info)));
    tokio::spawn(notify(Arc::clone(&shared)));

    let iface = config.can.interface.clone();
    let mut log = EventLog::default();
    let mut stopping = false;
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    loop {
        tick.tick().await;
        if !stopping && shutdown.is_triggered() {
            stopping = true;
            tracing::info!(
                signal = shutdown.signal_name().unwrap_or("none"),
                "stopping: sending the safe command set"
            );
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        }
        while let Ok(e) = channels.events.pop() {
            log.log(&e, &iface);
        }
        let mut last = None;
        while let Ok(s) = channels.snapshots.pop() {
            last = Some(s);
        }
        if let Some(s) = last
            && let Ok(mut l) = latest.lock()
        {
            *l = Some(s);
        }
        if shared.finished.load(Ordering::Acquire) {
            break;
        }
    }
    while let Ok(e) = channels.events.pop() {
        log.log(&e, &iface);
    }
    log.flush();
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    if let Some(h) = recorder {
        // Off the runtime thread: a recorder stuck on its file must not stall this runtime.
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
    if let Some(t) = status_task {
        t.abort();
    }
    if let Some(p) = &config.telemetry.status_socket {
        let _ = std::fs::remove_file(p);
    }
}

/// Exit status after a second stop signal.
pub const SECOND_SIGNAL_EXIT: i32 = 130;

/// Ends the process from a signal handler: the shutdown may be held up (a stuck recording file,
/// a full log pipe) and a second signal must still work.
fn exit_at_once() {
    const MSG: &[u8] = b"chassisd: second signal: exiting at once\n";
    #[allow(unsafe_code)]
    // SAFETY: write(2) is async-signal-safe; MSG is a static buffer.
    unsafe {
        let _ = libc::write(2, MSG.as_ptr().cast(), MSG.len());
    }
    signal_hook::low_level::exit(SECOND_SIGNAL_EXIT);
}

/// `READY=1` once the socket is open and the required inputs have been valid; `WATCHDOG=1`
/// only while the loop's tick counter moves; `STATUS=` on mode changes.
async fn notify(shared: Arc<Shared>) {
    let watchdog = sd_notify::watchdog_enabled();
    let every = watchdog.map_or(Duration::from_millis(100), |w| {
        (w / 2).clamp(Duration::from_millis(10), Duration::from_millis(500))
    });
    let mut interval = tokio::time::interval(every);
    let mut ready = false;
    let mut last_ticks = 0u64;
    let mut last_mode = None;
    let mut stalled = false;
    loop {
        interval.tick().await;
        if shared.finished.load(Ordering::Acquire) {
            return;
        }
        let mode = shared.mode();
        if last_mode != Some(mode) {
            last_mode = Some(mode);
            let status = format!("STATUS=mode {}", mode.label());
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Custom(&status)]);
        }
        if !ready && shared.inputs_valid.load(Ordering::Acquire) {
            ready = true;
            tracing::info!("inputs valid: READY=1");
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
        }
        if watchdog.is_some() {
            let ticks = shared.ticks.load(Ordering::Acquire);
            if ticks != last_ticks {
                last_ticks = ticks;
                if stalled {
                    tracing::info!("control loop running again: watchdog pings resumed");
                    stalled = false;
                }
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            } else if !stalled {
                stalled = true;
                tracing::error!("control loop stalled: watchdog pings withheld");
            }
        }
    }
}

async fn status_server(
    listener: tokio::net::UnixListener,
    latest: Arc<Mutex<Option<Snapshot>>>,
    info: StaticInfo,
) {
    loop {
        let Ok((mut stream, _)) = listener.accept().await else {
            continue;
        };
        let snap = latest.lock().ok().and_then(|l| *l);
        let body = match snap {
            Some(s) => serde_json::to_vec(&StatusDoc::new(&s, &info)).unwrap_or_default(),
            None => b"{}".to_vec(),
        };
        tokio::spawn(async move {
            let _ = stream.write_all(&body).await;
            let _ = stream.shutdown().await;
        });
    }
}

fn start_recorder(
    mut records: rtrb::Consumer<TickRecord>,
    file: std::fs::File,
    path: PathBuf,
    shared: Arc<Shared>,
) -> Result<std::thread::JoinHandle<()>, Error> {
    tracing::info!(path = %path.display(), "recording ticks");
    std::thread::Builder::new()
        .name("chassisd-rec".into())
        .spawn(move || {
            let mut w = std::io::BufWriter::new(file);
            let _ = writeln!(w, "{}", TickRecord::CSV_HEADER);
            loop {
                let done = shared.finished.load(Ordering::Acquire);
                let mut n = 0;
                while let Ok(r) = records.pop() {
                    let _ = r.write_csv(&mut w);
                    n += 1;
                }
                if done {
                    break;
                }
                if n == 0 {
                    let _ = w.flush();
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            let _ = w.flush();
        })
        .map_err(Error::Thread)
}

/// Formats loop events into log lines (overruns and stale suppressions are summarised).
#[derive(Debug, Default)]
struct EventLog {
    overruns: u64,
    overrun_events: u64,
    last_overrun_log: Option<std::time::Instant>,
    stale: u64,
}

fn reason_text(r: Reason) -> String {
    match r {
        Reason::InputInvalid(i) => format!("{} invalid", i.def().name),
        other => format!("{other:?}"),
    }
}

impl EventLog {
    fn flush(&mut self) {
        if self.overrun_events > 0 {
            tracing::warn!(
                missed = self.overruns,
                events = self.overrun_events,
                "control loop overran its deadlines"
            );
            self.overruns = 0;
            self.overrun_events = 0;
        }
        if self.stale > 0 {
            tracing::warn!(ticks = self.stale, "commands suppressed: inputs stale");
            self.stale = 0;
        }
    }

    fn log(&mut self, e: &Event, iface: &str) {
        match *e {
            Event::Mode { from, to, reason } => {
                tracing::info!(
                    from = from.label(),
                    to = to.label(),
                    reason = %reason_text(reason),
                    "mode {} -> {}",
                    from.label(),
                    to.label()
                );
            }
            Event::Validity {
                input,
                valid,
                timed_out,
            } => {
                if valid {
                    tracing::info!(input = input.def().name, "input valid");
                } else {
                    tracing::warn!(
                        input = input.def().name,
                        timed_out,
                        "input invalid{}",
                        if timed_out { " (timed out)" } else { "" }
                    );
                }
            }
            Event::Fault(f) => tracing::warn!(fault = f.name(), "fault latched: {}", f.name()),
            Event::Law { from, to } => {
                tracing::info!(
                    from = from.label(),
                    to = to.label(),
                    "suspension law changed"
                );
            }
            Event::ErrorFrame { bits, data } => {
                let text = socketcan::CanErrorFrame::new_error(bits, &data).map_or_else(
                    |_| format!("error class {bits:#x}"),
                    |f| f.into_error().to_string(),
                );
                let busoff = bits & libc::CAN_ERR_BUSOFF != 0;
                tracing::warn!(
                    class = format!("{bits:#x}"),
                    data = format!("{data:02x?}"),
                    bus_off = busoff,
                    "CAN error frame: {text}"
                );
                if busoff {
                    restart_after_bus_off(iface.to_string());
                }
            }
            Event::Link { up, error } => {
                if up {
                    tracing::info!("CAN interface {iface} is back up");
                } else {
                    tracing::error!(
                        error = ?error,
                        "CAN interface {iface} is down: safe stop until it returns"
                    );
                }
            }
            Event::BusOffRecovered { restarted } => {
                tracing::info!(restarted, "bus-off recovered");
            }
            Event::Overrun { missed, .. } => {
                self.overruns += missed;
                self.overrun_events += 1;
                let now = std::time::Instant::now();
                if self
                    .last_overrun_log
                    .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
                {
                    self.last_overrun_log = Some(now);
                    self.flush();
                }
            }
            Event::SendFailed { id, error } => {
                tracing::warn!(id = format!("{id:#05x}"), %error, "send failed");
            }
            Event::StaleSuppressed => self.stale += 1,
            Event::SafeSetSent => tracing::info!(
                "safe command set sent: zero forces, valves closed, ABS pass-through, \
                 heartbeat SafeStop"
            ),
        }
    }
}

/// On bus-off, ask the kernel to restart the controller when it does not do so itself
/// (`restart-ms` 0). Runs off the loop, on a blocking thread.
fn restart_after_bus_off(iface: String) {
    tokio::task::spawn_blocking(move || {
        let Ok(can) = socketcan::CanInterface::open(&iface) else {
            return;
        };
        match can.restart_ms() {
            Ok(Some(ms)) if ms > 0 => {
                tracing::info!(restart_ms = ms, "the kernel restarts {iface} after bus-off");
            }
            _ => match can.restart() {
                Ok(()) => tracing::info!("restarted {iface} after bus-off"),
                Err(e) => tracing::warn!(
                    "cannot restart {iface} after bus-off ({e}); waiting for traffic to resume"
                ),
            },
        }
    });
}
