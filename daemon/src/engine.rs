//! One control tick, as data (DESIGN §3): drain the socket → E2E-check and decode each frame
//! → latest-value mailbox → controller input (signals + validity) → supervisor mode → laws →
//! safety gate → encode with E2E → send (commands first, heartbeat last) → record.
//!
//! [`Engine`] owns all of that state in fixed-size fields: after construction a tick does not
//! allocate, lock, format or log. Events and records leave through a [`Sink`].

use chassis_can::e2e::{CounterStatus, E2eConfig, E2eReceiver, E2eSender, Verdict};
use chassis_can::messages::{
    AbsCmd, ActuatorForceCmd, ActuatorStatus, AirPressure, AirValveCmd, BodyImu, BrakePressure,
    ChassisdStatus, FallbackState, HubAccel, Mode, PlantSync, RideHeight, SuspController,
    VehicleRef, WheelSpeed,
};
use chassis_can::{Message, MessageDef};

use crate::clock::Clock;
use crate::config::{ClockMode, Config, InputSet};
use crate::control::{
    Abs, AbsState, ControlInput, ControlOutput, Sampled, Suspension, SuspensionState, Valves,
};
use crate::estimator::Estimator;
use crate::io::{FrameKind, Input, RxFrame, Transport, TransportError};
use crate::safety::{SafetyGate, may_send};
use crate::supervisor::{Conditions, Supervisor};
use crate::telemetry::{
    Event, Fault, Faults, FrameCounters, Histogram, InputStatus, Snapshot, TickRecord,
};
use controllers::abs::LevellingState;

/// Most frames handled in one drain (the rest wait for the next tick).
pub const MAX_DRAIN: usize = 512;

/// Ticks of safe commands sent after a shutdown request before the loop ends.
pub const SHUTDOWN_TICKS: u32 = 3;

/// Where the loop's events and tick records go.
pub trait Sink {
    /// A log event.
    fn event(&mut self, e: Event);
    /// One tick's record.
    fn record(&mut self, r: &TickRecord);
}

/// A sink that drops everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl Sink for NullSink {
    fn event(&mut self, _e: Event) {}
    fn record(&mut self, _r: &TickRecord) {}
}

/// Timing of one tick, from the runner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickTiming {
    /// When the tick should have started (deadline, or the SYNC frame's reception), ns.
    pub planned_ns: u64,
    /// When it started, ns.
    pub start_ns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BadKind {
    None,
    Crc,
    Counter,
    Other,
}

const OUT_FORCE: usize = 0;
const OUT_VALVE: usize = 1;
const OUT_ABS: usize = 2;
const OUT_STATUS: usize = 3;

/// The loop's state.
#[derive(Debug)]
pub struct Engine {
    period_ns: u64,
    dt: f64,
    clock: ClockMode,
    required: InputSet,
    e2e: [E2eConfig; Input::COUNT],
    stale_ns: u64,
    bus_off_recovery_ns: u64,
    tx_every: [u32; 4],

    rx: [E2eReceiver; Input::COUNT],
    last_bad: [BadKind; Input::COUNT],
    range_errors: [u32; Input::COUNT],
    prev_valid: [bool; Input::COUNT],
    valid: [bool; Input::COUNT],
    input: ControlInput,

    estimator: Estimator,
    suspension: Suspension,
    suspension_state: SuspensionState,
    abs: Abs,
    abs_state: AbsState,
    valves: Valves,
    valve_state: LevellingState,
    supervisor: Supervisor,
    gate: SafetyGate,
    senders: [E2eSender; 4],

    faults: Faults,
    law: SuspController,
    link_down: bool,
    link_gone: bool,
    last_reopen_ns: u64,
    bus_off_since: Option<u64>,
    rx_since_bus_off: bool,
    tx_since_bus_off: bool,
    error_passive: bool,
    sync_lost: bool,
    engaged_since_ns: Option<u64>,
    sync_step: u32,
    sync_seen: bool,
    /// Kernel reception time (monotonic) of the last SYNC seen, for the loop timing: in
    /// lockstep the frames themselves carry plant-clock times.
    sync_kernel_rx_ns: Option<u64>,
    internal: bool,
    shutdown: bool,
    shutdown_ticks: u32,
    send_failing: bool,

    tick: u64,
    overruns: u64,
    frames: FrameCounters,
    wake: Histogram,
    compute: Histogram,
    s2c: Histogram,
    last_out: ControlOutput,
    now_ns: u64,
}

fn store<M: Message>(slot: &mut Sampled<M>, payload: &[u8], rx_ns: u64) -> bool {
    match M::decode(payload) {
        Ok(v) => {
            slot.value = v;
            slot.rx_ns = rx_ns;
            true
        }
        Err(_) => false,
    }
}

impl Engine {
    /// A loop in Init, from a validated configuration.
    ///
    /// # Errors
    /// The controllers crate rejects the suspension parameters.
    pub fn new(cfg: &Config) -> Result<Self, crate::Error> {
        #[allow(clippy::cast_precision_loss)]
        let dt = cfg.timing.period_ns as f64 / 1e9;
        let suspension = Suspension::new(&cfg.suspension).map_err(crate::Error::Controller)?;
        let abs = Abs::new(&cfg.abs).map_err(crate::Error::Controller)?;
        let valves = Valves::new(&cfg.air_valves).map_err(crate::Error::Controller)?;
        Ok(Self {
            period_ns: cfg.timing.period_ns,
            dt,
            clock: cfg.timing.clock,
            required: cfg.supervisor.required,
            e2e: cfg.e2e,
            stale_ns: cfg.limits.stale_input_ns,
            bus_off_recovery_ns: cfg.supervisor.bus_off_recovery_ns,
            tx_every: [
                cfg.tx_every(&chassis_can::messages::ACTUATOR_FORCE_CMD),
                cfg.tx_every(&chassis_can::messages::AIR_VALVE_CMD),
                cfg.tx_every(&chassis_can::messages::ABS_CMD),
                cfg.tx_every(&chassis_can::messages::CHASSISD_STATUS),
            ],
            rx: [E2eReceiver::new(); Input::COUNT],
            last_bad: [BadKind::None; Input::COUNT],
            range_errors: [0; Input::COUNT],
            prev_valid: [false; Input::COUNT],
            valid: [false; Input::COUNT],
            input: ControlInput::default(),
            estimator: Estimator::new(&cfg.suspension.estimator, &cfg.vehicle),
            suspension_state: suspension.new_state(),
            suspension,
            abs_state: abs.new_state(),
            abs,
            valve_state: valves.new_state(),
            valves,
            supervisor: Supervisor::new(cfg.supervisor),
            gate: SafetyGate::new(cfg.limits),
            senders: [E2eSender::new(); 4],
            faults: Faults::default(),
            law: SuspController::Passive,
            link_down: false,
            link_gone: false,
            last_reopen_ns: 0,
            bus_off_since: None,
            rx_since_bus_off: false,
            tx_since_bus_off: false,
            error_passive: false,
            sync_lost: false,
            engaged_since_ns: None,
            sync_step: 0,
            sync_seen: false,
            sync_kernel_rx_ns: None,
            internal: false,
            shutdown: false,
            shutdown_ticks: 0,
            send_failing: false,
            tick: 0,
            overruns: 0,
            frames: FrameCounters::default(),
            wake: Histogram::new(),
            compute: Histogram::new(),
            s2c: Histogram::new(),
            last_out: ControlOutput::SAFE,
            now_ns: 0,
        })
    }

    /// The current mode.
    #[must_use]
    pub const fn mode(&self) -> Mode {
        self.supervisor.mode()
    }

    /// Latched faults.
    #[must_use]
    pub const fn faults(&self) -> Faults {
        self.faults
    }

    /// Ticks run.
    #[must_use]
    pub const fn ticks(&self) -> u64 {
        self.tick
    }

    /// Deadline overruns counted.
    #[must_use]
    pub const fn overruns(&self) -> u64 {
        self.overruns
    }

    /// The last gated output.
    #[must_use]
    pub const fn last_output(&self) -> &ControlOutput {
        &self.last_out
    }

    /// The suspension law in the loop.
    #[must_use]
    pub const fn law(&self) -> SuspController {
        self.law
    }

    /// Every required input is valid (as of the last tick).
    #[must_use]
    pub fn required_valid(&self) -> bool {
        self.required.iter().all(|i| self.valid[i as usize])
    }

    /// The loop period, ns.
    #[must_use]
    pub const fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Asks for the shutdown sequence: the safe set for [`SHUTDOWN_TICKS`] ticks, then end.
    pub fn request_shutdown(&mut self) {
        self.shutdown = true;
    }

    /// True once the shutdown sequence is complete.
    #[must_use]
    pub const fn finished(&self) -> bool {
        self.shutdown && self.shutdown_ticks >= SHUTDOWN_TICKS
    }

    /// Lockstep: SYNC frames stopped (set by the runner) or came back.
    pub fn set_sync_lost(&mut self, lost: bool, sink: &mut impl Sink) {
        if lost && !self.sync_lost && self.faults.latch(Fault::SyncLost) {
            sink.event(Event::Fault(Fault::SyncLost));
        }
        self.sync_lost = lost;
    }

    /// True while the runner has declared lockstep sync lost.
    #[must_use]
    pub const fn sync_is_lost(&self) -> bool {
        self.sync_lost
    }

    /// True once any valid SYNC frame was seen.
    #[must_use]
    pub const fn sync_seen(&self) -> bool {
        self.sync_seen
    }

    /// Counts missed deadlines (the runner skips them; it never bursts).
    pub fn add_overruns(&mut self, missed: u64, late_ns: u64, sink: &mut impl Sink) {
        self.overruns += missed;
        sink.event(Event::Overrun { missed, late_ns });
        if self.faults.latch(Fault::Overrun) {
            sink.event(Event::Fault(Fault::Overrun));
        }
    }

    fn latch(&mut self, f: Fault, sink: &mut impl Sink) {
        if self.faults.latch(f) {
            sink.event(Event::Fault(f));
        }
    }

    fn link_error(&mut self, e: TransportError, now: u64, sink: &mut impl Sink) {
        match e {
            TransportError::Down | TransportError::NoDevice => {
                if e == TransportError::NoDevice {
                    self.link_gone = true;
                }
                if !self.link_down {
                    self.link_down = true;
                    self.last_reopen_ns = now;
                    sink.event(Event::Link {
                        up: false,
                        error: Some(e),
                    });
                    self.latch(Fault::IfaceDown, sink);
                }
            }
            TransportError::Busy | TransportError::Os(_) => {}
        }
    }

    /// Drains received frames into the mailbox. In `can-sync` mode it stops right after a
    /// valid `PLANT_SYNC` (the frames behind it belong to the next step); returns the step of
    /// the last valid SYNC seen.
    pub fn drain(
        &mut self,
        transport: &mut impl Transport,
        now: u64,
        sink: &mut impl Sink,
    ) -> Option<u32> {
        let lockstep = self.clock == ClockMode::CanSync;
        let mut seen = None;
        self.now_ns = now;
        if self.link_gone && now.saturating_sub(self.last_reopen_ns) >= 200_000_000 {
            self.last_reopen_ns = now;
            if transport.reopen().is_ok() {
                self.link_gone = false;
            }
        }
        for _ in 0..MAX_DRAIN {
            match transport.recv() {
                Ok(Some(mut f)) => {
                    // Lockstep: the plant's frames belong to the step after the last SYNC;
                    // they are judged on the plant's clock (step × period), so a slow machine
                    // never makes them look stale or late.
                    let t = if lockstep { self.next_step_ns() } else { now };
                    let kernel_rx_ns = f.rx_ns;
                    if lockstep {
                        f.rx_ns = t;
                    }
                    if let Some(step) = self.on_frame(&f, t, sink) {
                        seen = Some(step);
                        self.sync_kernel_rx_ns = Some(kernel_rx_ns);
                        if lockstep {
                            return seen;
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.link_error(e, now, sink);
                    break;
                }
            }
        }
        seen
    }

    fn on_frame(&mut self, f: &RxFrame, now: u64, sink: &mut impl Sink) -> Option<u32> {
        match f.kind {
            FrameKind::Error => {
                self.on_error_frame(f, now, sink);
                return None;
            }
            FrameKind::Remote => {
                self.frames.rx_unknown += 1;
                return None;
            }
            FrameKind::Data => {}
        }
        let input = if f.extended { None } else { Input::by_id(f.id) };
        let Some(input) = input else {
            self.frames.rx_unknown += 1;
            return None;
        };
        self.frames.rx_frames += 1;
        if self.bus_off_since.is_some() {
            self.rx_since_bus_off = true;
        }
        let i = input as usize;
        let def = input.def();
        let payload = f.payload();
        let verdict = self.rx[i].check(def, &self.e2e[i], payload, f.rx_ns, now);
        if !verdict.accepted() {
            // Only remembered to name the fault if the input then times out: what came in
            // place of its genuine frames. A rejected frame decides nothing else.
            self.last_bad[i] = match verdict {
                Verdict::CrcError { .. } => BadKind::Crc,
                Verdict::Counter(CounterStatus::Repeated | CounterStatus::Jump { .. }) => {
                    BadKind::Counter
                }
                _ => BadKind::Other,
            };
            return None;
        }
        // An accepted frame ends a run of rejected ones, except the first frame after a
        // timeout: the rejected frames are then what timed the input out, and name its fault.
        if verdict != Verdict::Ok(CounterStatus::Initial) {
            self.last_bad[i] = BadKind::None;
        }
        // Only frames that passed E2E and decode in range reach the mailbox.
        let rx = f.rx_ns;
        let ok = match input {
            Input::PlantSync => {
                return match PlantSync::decode(payload) {
                    Ok(s) => {
                        self.sync_step = s.step;
                        self.sync_seen = true;
                        Some(s.step)
                    }
                    Err(_) => {
                        self.range_errors[i] += 1;
                        None
                    }
                };
            }
            Input::BodyImu => store::<BodyImu>(&mut self.input.imu, payload, rx),
            Input::RideHeight => store::<RideHeight>(&mut self.input.ride, payload, rx),
            Input::WheelSpeed => store::<WheelSpeed>(&mut self.input.wheel, payload, rx),
            Input::HubAccel => store::<HubAccel>(&mut self.input.hub, payload, rx),
            Input::BrakePressure => store::<BrakePressure>(&mut self.input.brake, payload, rx),
            Input::VehicleRef => store::<VehicleRef>(&mut self.input.vehicle, payload, rx),
            Input::AirPressure => store::<AirPressure>(&mut self.input.air, payload, rx),
            Input::ActuatorStatus => store::<ActuatorStatus>(&mut self.input.actuator, payload, rx),
        };
        if !ok {
            self.range_errors[i] += 1;
            self.latch(Fault::SensorRange, sink);
        }
        None
    }

    fn on_error_frame(&mut self, f: &RxFrame, now: u64, sink: &mut impl Sink) {
        self.frames.error_frames += 1;
        let bits = f.id & libc::CAN_ERR_MASK;
        sink.event(Event::ErrorFrame { bits, data: f.data });
        if bits & libc::CAN_ERR_BUSOFF != 0 {
            self.bus_off_since = Some(now);
            self.rx_since_bus_off = false;
            self.tx_since_bus_off = false;
            self.latch(Fault::BusOff, sink);
        }
        if bits & libc::CAN_ERR_CRTL != 0 {
            #[allow(clippy::cast_possible_truncation)]
            let passive = (libc::CAN_ERR_CRTL_RX_PASSIVE | libc::CAN_ERR_CRTL_TX_PASSIVE) as u8;
            #[allow(clippy::cast_possible_truncation)]
            let active = libc::CAN_ERR_CRTL_ACTIVE as u8;
            if f.data[1] & passive != 0 {
                self.error_passive = true;
                self.latch(Fault::BusErrorPassive, sink);
            }
            if f.data[1] & active != 0 {
                self.error_passive = false;
            }
        }
        if bits & libc::CAN_ERR_RESTARTED != 0 && self.bus_off_since.is_some() {
            self.bus_off_since = None;
            sink.event(Event::BusOffRecovered { restarted: true });
        }
    }

    fn update_validity(&mut self, now: u64, sink: &mut impl Sink) -> Conditions {
        let mut c = Conditions::default();
        for input in Input::ALL {
            let i = input as usize;
            let cfg = &self.e2e[i];
            let rx_valid = self.rx[i].poll(cfg, now);
            let last = self.rx[i].last_good_ns().unwrap_or(0);
            let value_rx = self.value_rx(input).unwrap_or(last);
            // Valid: E2E validity, and a value that decoded in range recently.
            let valid = rx_valid && value_rx != 0 && now.saturating_sub(value_rx) <= cfg.timeout_ns;
            self.valid[i] = valid;
            if valid != self.prev_valid[i] {
                let timed_out = self.rx[i].is_timed_out() || (rx_valid && !valid);
                sink.event(Event::Validity {
                    input,
                    valid,
                    timed_out,
                });
                if !valid && self.required.contains(input) {
                    // An input becomes invalid only when its genuine frames stop (rejected
                    // frames never invalidate it); the fault names what came in their place.
                    let f = match self.last_bad[i] {
                        BadKind::Crc => Fault::InputCrc,
                        BadKind::Counter => Fault::InputCounter,
                        BadKind::Other | BadKind::None => Fault::InputTimeout,
                    };
                    self.latch(f, sink);
                }
                self.prev_valid[i] = valid;
            }
            if self.required.contains(input) && !valid && c.first_invalid.is_none() {
                c.first_invalid = Some(input);
            }
        }
        c.all_required_valid = c.first_invalid.is_none();
        self.input.imu.valid = self.valid[Input::BodyImu as usize];
        self.input.ride.valid = self.valid[Input::RideHeight as usize];
        self.input.wheel.valid = self.valid[Input::WheelSpeed as usize];
        self.input.hub.valid = self.valid[Input::HubAccel as usize];
        self.input.brake.valid = self.valid[Input::BrakePressure as usize];
        self.input.vehicle.valid = self.valid[Input::VehicleRef as usize];
        self.input.air.valid = self.valid[Input::AirPressure as usize];
        self.input.actuator.valid = self.valid[Input::ActuatorStatus as usize];
        c
    }

    /// Plant time of the step whose frames arrive now (lockstep): the step after the last
    /// SYNC, or step 0 before any. Offset by one period, so no frame carries the time 0 that
    /// marks "never received".
    fn next_step_ns(&self) -> u64 {
        let next = if self.sync_seen {
            u64::from(self.sync_step) + 1
        } else {
            0
        };
        (next + 1) * self.period_ns
    }

    /// Reception time of the latest in-range value of an input's mailbox slot (`None` for
    /// PLANT_SYNC, which has no value slot).
    fn value_rx(&self, input: Input) -> Option<u64> {
        Some(match input {
            Input::PlantSync => return None,
            Input::BodyImu => self.input.imu.rx_ns,
            Input::RideHeight => self.input.ride.rx_ns,
            Input::WheelSpeed => self.input.wheel.rx_ns,
            Input::HubAccel => self.input.hub.rx_ns,
            Input::BrakePressure => self.input.brake.rx_ns,
            Input::VehicleRef => self.input.vehicle.rx_ns,
            Input::AirPressure => self.input.air.rx_ns,
            Input::ActuatorStatus => self.input.actuator.rx_ns,
        })
    }

    /// The oldest reception time among the required inputs' latest values.
    fn oldest_required_rx(&self) -> u64 {
        let mut oldest = u64::MAX;
        for input in self.required.iter() {
            let Some(rx) = self.value_rx(input) else {
                continue;
            };
            oldest = oldest.min(rx);
        }
        oldest
    }

    fn send<M: Message>(
        &mut self,
        out: usize,
        msg: &M,
        transport: &mut impl Transport,
        sink: &mut impl Sink,
    ) {
        let def: &MessageDef = M::DEF;
        if !may_send(def) {
            self.frames.tx_blocked += 1;
            self.internal = true;
            return;
        }
        // The counter advances only for frames that went out: a failed send reuses it, so
        // receivers see no gap for a frame that never reached the bus.
        let saved = self.senders[out];
        let Ok(payload) = self.senders[out].encode(msg) else {
            self.senders[out] = saved;
            // Out of the DBC range after the gate: never send it; the next tick is safe.
            self.internal = true;
            self.latch(Fault::Internal, sink);
            return;
        };
        match transport.send(def.id, payload.as_slice()) {
            Ok(()) => {
                self.frames.tx_frames += 1;
                self.send_failing = false;
                if self.bus_off_since.is_some() {
                    self.tx_since_bus_off = true;
                }
                if self.link_down {
                    self.link_down = false;
                    sink.event(Event::Link {
                        up: true,
                        error: None,
                    });
                }
            }
            Err(e) => {
                self.senders[out] = saved;
                self.frames.tx_errors += 1;
                self.link_error(e, self.now_ns, sink);
                if !matches!(e, TransportError::Down | TransportError::NoDevice)
                    && !self.send_failing
                {
                    self.send_failing = true;
                    sink.event(Event::SendFailed {
                        id: def.id,
                        error: e,
                    });
                }
            }
        }
    }

    /// Drain, then the rest of the tick.
    pub fn tick<C: Clock>(
        &mut self,
        transport: &mut impl Transport,
        clock: &C,
        timing: TickTiming,
        sink: &mut impl Sink,
    ) {
        self.drain(transport, timing.start_ns, sink);
        self.step(transport, clock, timing, sink);
    }

    /// Everything after the drain: validity, mode, laws, gate, send, record.
    #[allow(clippy::too_many_lines)]
    pub fn step<C: Clock>(
        &mut self,
        transport: &mut impl Transport,
        clock: &C,
        timing: TickTiming,
        sink: &mut impl Sink,
    ) {
        let now = clock.now_ns().max(timing.start_ns);
        self.now_ns = now;
        let wake = timing.start_ns.saturating_sub(timing.planned_ns);
        self.wake.record(wake);

        // Bus-off: recovered once traffic flows both ways for the recovery time.
        if let Some(t) = self.bus_off_since
            && now.saturating_sub(t) >= self.bus_off_recovery_ns
            && self.rx_since_bus_off
            && self.tx_since_bus_off
        {
            self.bus_off_since = None;
            sink.event(Event::BusOffRecovered { restarted: false });
        }

        // Lockstep: validity and mode timing on the plant's clock (the SYNC step being
        // answered); the loop's own timing and bus-off recovery stay on the monotonic clock.
        let plant_now = if self.clock == ClockMode::CanSync {
            (u64::from(self.sync_step) + 1) * self.period_ns
        } else {
            now
        };
        let mut cond = self.update_validity(plant_now, sink);
        cond.link_down = self.link_down;
        cond.bus_off = self.bus_off_since.is_some();
        cond.sync_lost = self.sync_lost;
        cond.internal = self.internal;
        cond.shutdown = self.shutdown;
        self.internal = false;
        // The actuator ECU's status reflects its previous poll: a fallback it reports is ours
        // to latch only once its status can reflect our Active/Degraded heartbeat (received
        // more than two periods after we engaged), not the Standby or SafeStop before it.
        if self.input.actuator.valid
            && matches!(self.mode(), Mode::Active | Mode::Degraded)
            && self
                .engaged_since_ns
                .is_some_and(|t| self.input.actuator.rx_ns > t + 2 * self.period_ns)
            && matches!(
                self.input.actuator.value.fallback_state,
                FallbackState::PassiveHeartbeatLost | FallbackState::PassiveInvalidCommand
            )
        {
            self.latch(Fault::ActuatorFallback, sink);
        }

        if let Some((from, to, reason)) = self.supervisor.update(plant_now, &cond) {
            sink.event(Event::Mode { from, to, reason });
        }
        let mode = self.mode();
        if matches!(mode, Mode::Active | Mode::Degraded) {
            self.engaged_since_ns.get_or_insert(plant_now);
        } else {
            self.engaged_since_ns = None;
        }

        // Estimator runs every tick on what is valid, so it is warm when the mode allows use.
        let imu = self.input.imu.valid.then_some((
            self.input.imu.value.heave_accel,
            self.input.imu.value.pitch_rate,
            self.input.imu.value.roll_rate,
        ));
        let heights = self.input.ride.valid.then_some([
            self.input.ride.value.ride_height_fl,
            self.input.ride.value.ride_height_fr,
            self.input.ride.value.ride_height_rl,
            self.input.ride.value.ride_height_rr,
        ]);
        self.input.estimate = self.estimator.update(imu, heights, self.dt);

        let oldest = self.oldest_required_rx();
        let stale = oldest == 0 || plant_now.saturating_sub(oldest) > self.stale_ns;
        let (out, law) = match mode {
            Mode::Active | Mode::Degraded if !(stale && mode == Mode::Active) => {
                let (force, law) =
                    self.suspension
                        .step(&mut self.suspension_state, &self.input, self.dt);
                let valve = self
                    .valves
                    .step(&mut self.valve_state, &self.input, self.dt);
                let (abs_p, abs_on) = self.abs.step(&mut self.abs_state, &self.input, self.dt);
                let want = ControlOutput {
                    force_n: force,
                    valve,
                    abs_pressure_kpa: abs_p,
                    abs_modulating: abs_on,
                };
                let demand = self
                    .input
                    .vehicle
                    .valid
                    .then_some(self.input.vehicle.value.driver_brake_demand);
                let (out, rep) = self.gate.apply(&want, self.dt, demand);
                if rep.clamped {
                    self.frames.clamped += 1;
                    self.latch(Fault::SafetyClamp, sink);
                }
                if rep.non_finite {
                    self.internal = true;
                    self.latch(Fault::Internal, sink);
                }
                (out, law)
            }
            Mode::Active => {
                // Inputs still E2E-valid but older than the stale limit.
                self.frames.stale_suppressed += 1;
                sink.event(Event::StaleSuppressed);
                (self.gate.safe(), SuspController::Passive)
            }
            _ => {
                // Outputs off: the stateful laws start afresh when the mode allows them again.
                self.suspension.reset(&mut self.suspension_state);
                self.abs_state = self.abs.new_state();
                self.valve_state = self.valves.new_state();
                (self.gate.safe(), SuspController::Passive)
            }
        };
        if law != self.law {
            sink.event(Event::Law {
                from: self.law,
                to: law,
            });
            self.law = law;
        }
        self.last_out = out;

        // Commands of this step first, heartbeat last.
        let k = self.tick;
        let due = |every: u32| every <= 1 || k.is_multiple_of(u64::from(every));
        let shutting_down = self.shutdown;
        if due(self.tx_every[OUT_FORCE]) || shutting_down {
            let m = ActuatorForceCmd {
                force_fl: out.force_n[0],
                force_fr: out.force_n[1],
                force_rl: out.force_n[2],
                force_rr: out.force_n[3],
            };
            self.send(OUT_FORCE, &m, transport, sink);
        }
        if due(self.tx_every[OUT_VALVE]) || shutting_down {
            let m = AirValveCmd {
                valve_fl: out.valve[0],
                valve_fr: out.valve[1],
                valve_rl: out.valve[2],
                valve_rr: out.valve[3],
            };
            self.send(OUT_VALVE, &m, transport, sink);
        }
        if due(self.tx_every[OUT_ABS]) || shutting_down {
            let m = AbsCmd {
                pressure_cmd_fl: out.abs_pressure_kpa[0],
                pressure_cmd_fr: out.abs_pressure_kpa[1],
                pressure_cmd_rl: out.abs_pressure_kpa[2],
                pressure_cmd_rr: out.abs_pressure_kpa[3],
                abs_active_fl: out.abs_modulating[0],
                abs_active_fr: out.abs_modulating[1],
                abs_active_rl: out.abs_modulating[2],
                abs_active_rr: out.abs_modulating[3],
            };
            self.send(OUT_ABS, &m, transport, sink);
        }
        let mut hb = ChassisdStatus {
            mode,
            #[allow(clippy::cast_possible_truncation)]
            sync_echo: if self.clock == ClockMode::CanSync {
                self.sync_step as u16
            } else {
                0
            },
            susp_controller: law,
            overrun_count: u16::try_from(self.overruns).unwrap_or(u16::MAX),
            ..ChassisdStatus::default()
        };
        self.faults.apply(&mut hb);
        self.send(OUT_STATUS, &hb, transport, sink);
        let sent = clock.now_ns();

        if shutting_down && mode == Mode::SafeStop {
            self.shutdown_ticks += 1;
            if self.shutdown_ticks == 1 {
                sink.event(Event::SafeSetSent);
            }
        }
        self.compute.record(sent.saturating_sub(timing.start_ns));
        // Sensor→command latency is a wall-clock figure: not measured in lockstep, where the
        // frames carry plant time.
        if mode == Mode::Active
            && self.clock != ClockMode::CanSync
            && oldest != 0
            && oldest != u64::MAX
        {
            self.s2c.record(sent.saturating_sub(oldest));
        }

        let mut valid_mask = 0u16;
        for input in Input::ALL {
            if self.valid[input as usize] {
                valid_mask |= 1 << input as u16;
            }
        }
        let est = &self.input.estimate;
        let r = &self.input.ride.value;
        sink.record(&TickRecord {
            tick: k,
            planned_ns: timing.planned_ns,
            wake_ns: wake,
            compute_ns: sent.saturating_sub(timing.start_ns),
            sync_step: self.sync_step,
            mode: mode as u8,
            law: law as u8,
            valid_mask,
            faults: self.faults.0,
            heave_accel: self.input.imu.value.heave_accel,
            ride_height_m: [
                r.ride_height_fl,
                r.ride_height_fr,
                r.ride_height_rl,
                r.ride_height_rr,
            ],
            body_vel: est.corners.map(|c| c.body_mps),
            wheel_vel: est.corners.map(|c| c.wheel_mps),
            force_n: out.force_n,
            valve: out.valve,
            abs_kpa: out.abs_pressure_kpa,
        });
        self.tick += 1;
    }

    /// The state for the status endpoint.
    #[must_use]
    pub fn snapshot(&self) -> Snapshot {
        let now = self.now_ns;
        let mut inputs = [InputStatus::default(); Input::COUNT];
        for input in Input::ALL {
            let i = input as usize;
            inputs[i] = InputStatus {
                valid: self.valid[i],
                timed_out: self.rx[i].is_timed_out(),
                required: self.required.contains(input),
                stats: self.rx[i].stats,
                range_errors: self.range_errors[i],
                age_ns: self.rx[i]
                    .last_good_ns()
                    .map_or(u64::MAX, |t| now.saturating_sub(t)),
            };
        }
        Snapshot {
            now_ns: now,
            ticks: self.tick,
            mode: self.mode(),
            law: self.law,
            faults: self.faults,
            link_down: self.link_down,
            bus_off: self.bus_off_since.is_some(),
            error_passive: self.error_passive,
            sync_lost: self.sync_lost,
            overruns: self.overruns,
            sync_step: self.sync_step,
            inputs,
            frames: self.frames,
            wake: self.wake,
            compute: self.compute,
            sensor_to_command: self.s2c,
            force_n: self.last_out.force_n,
        }
    }

    /// Adds to the records-dropped counter (the runner's recorder ring was full).
    pub fn count_record_dropped(&mut self) {
        self.frames.records_dropped += 1;
    }

    /// Kernel reception time (monotonic clock) of the last accepted `PLANT_SYNC`, ns: the
    /// instant a SYNC-triggered tick was due, for its wake-up latency.
    #[must_use]
    pub fn last_sync_rx_ns(&self) -> Option<u64> {
        self.sync_kernel_rx_ns
    }
}
