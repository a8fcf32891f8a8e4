//! The virtual ECU's bus side: the actuator ECU that protects itself, and bus fault injection.
//!
//! [`ActuatorEcu`] receives ACTUATOR_FORCE_CMD, AIR_VALVE_CMD, ABS_CMD and the daemon's
//! CHASSISD_STATUS heartbeat. Every frame is E2E-checked ([`chassis_can::e2e`]); a frame that
//! fails is never applied. Commands are honoured only while the heartbeat is valid and reports
//! Active or Degraded. When the heartbeat is lost (no valid frame for
//! [`EcuConfig::heartbeat_timeout_cycles`] heartbeat cycle times) the actuators revert to the
//! fail-safe state — zero force, valves closed, driver brake pressure passing through — at the
//! latest one plant step after the timeout expires. A command message that goes invalid on its
//! own reverts only that actuator group.
//!
//! [`FaultInjector`] applies a scenario's bus faults to the frames the virtual ECU sends.

use std::collections::VecDeque;

use chassis_can::Message as _;
use chassis_can::e2e::{E2eConfig, E2eReceiver, Verdict};
use chassis_can::messages::{
    ABS_CMD, ACTUATOR_FORCE_CMD, AIR_VALVE_CMD, AbsCmd, ActuatorForceCmd, ActuatorStatus,
    AirValveCmd, CHASSISD_STATUS, ChassisdStatus, FallbackState, Mode,
};
use chassis_can::{MessageDef, Payload};

use crate::scenario::{BusFault, BusFaultKind, Commands};

/// Tuning of the actuator ECU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EcuConfig {
    /// Heartbeat lost after this many CHASSISD_STATUS cycle times without a valid frame.
    pub heartbeat_timeout_cycles: u32,
    /// A command message times out after this many of its cycle times.
    pub command_timeout_cycles: u32,
}

impl Default for EcuConfig {
    fn default() -> Self {
        Self {
            heartbeat_timeout_cycles: 5,
            command_timeout_cycles: 5,
        }
    }
}

impl EcuConfig {
    /// The heartbeat timeout, ns.
    #[must_use]
    pub fn heartbeat_timeout_ns(&self) -> u64 {
        u64::from(CHASSISD_STATUS.cycle_time_ms)
            * 1_000_000
            * u64::from(self.heartbeat_timeout_cycles)
    }
}

const FORCE: usize = 0;
const VALVE: usize = 1;
const ABS: usize = 2;
const HEARTBEAT: usize = 3;
const INPUTS: [&MessageDef; 4] = [
    &ACTUATOR_FORCE_CMD,
    &AIR_VALVE_CMD,
    &ABS_CMD,
    &CHASSISD_STATUS,
];

/// The actuator ECU of the virtual vehicle.
#[derive(Debug, Clone)]
pub struct ActuatorEcu {
    cfg: [E2eConfig; 4],
    rx: [E2eReceiver; 4],
    force: Option<ActuatorForceCmd>,
    valve: Option<AirValveCmd>,
    abs: Option<AbsCmd>,
    mode: Option<Mode>,
    sync_echo: Option<u16>,
    ever_valid: bool,
    state: FallbackState,
}

impl ActuatorEcu {
    /// A fresh ECU: passive (state Init) until the daemon's heartbeat is valid.
    #[must_use]
    pub fn new(config: EcuConfig) -> Self {
        let cfg = std::array::from_fn(|i| {
            let cycles = if i == HEARTBEAT {
                config.heartbeat_timeout_cycles
            } else {
                config.command_timeout_cycles
            };
            E2eConfig::for_message(INPUTS[i], cycles)
        });
        Self {
            cfg,
            rx: [E2eReceiver::new(); 4],
            force: None,
            valve: None,
            abs: None,
            mode: None,
            sync_echo: None,
            ever_valid: false,
            state: FallbackState::Init,
        }
    }

    /// Handles one received frame (any ID; others are ignored). Returns the E2E verdict for
    /// the messages this ECU consumes.
    pub fn on_frame(&mut self, id: u32, data: &[u8], rx_ns: u64, now_ns: u64) -> Option<Verdict> {
        let i = INPUTS.iter().position(|d| u32::from(d.id) == id)?;
        let verdict = self.rx[i].check(INPUTS[i], &self.cfg[i], data, rx_ns, now_ns);
        if verdict.accepted() {
            // Decoding can still reject a value outside the DBC range: never applied then.
            match i {
                FORCE => self.force = ActuatorForceCmd::decode(data).ok(),
                VALVE => self.valve = AirValveCmd::decode(data).ok(),
                ABS => self.abs = AbsCmd::decode(data).ok(),
                _ => {
                    if let Ok(st) = ChassisdStatus::decode(data) {
                        self.mode = Some(st.mode);
                        self.sync_echo = Some(st.sync_echo);
                    }
                }
            }
        }
        Some(verdict)
    }

    /// Reception time of the last accepted heartbeat (the ECU's clock), ns.
    #[must_use]
    pub fn last_heartbeat_ns(&self) -> Option<u64> {
        self.rx[HEARTBEAT].last_good_ns()
    }

    /// Reception time of the last accepted ACTUATOR_FORCE_CMD (the ECU's clock), ns.
    #[must_use]
    pub fn last_force_ns(&self) -> Option<u64> {
        self.rx[FORCE].last_good_ns()
    }

    /// SyncEcho of the last accepted heartbeat.
    #[must_use]
    pub fn sync_echo(&self) -> Option<u16> {
        self.sync_echo
    }

    fn heartbeat_ok(&self) -> bool {
        self.rx[HEARTBEAT].is_valid() && matches!(self.mode, Some(Mode::Active | Mode::Degraded))
    }

    /// Applies timeouts at `now_ns` and returns the commands the actuators follow now.
    pub fn poll(&mut self, now_ns: u64) -> Commands {
        for i in 0..4 {
            self.rx[i].poll(&self.cfg[i], now_ns);
        }
        let hb = self.heartbeat_ok();
        if hb {
            self.ever_valid = true;
        }
        let mut out = Commands::default();
        let mut all = true;
        if hb {
            if let (true, Some(f)) = (self.rx[FORCE].is_valid(), self.force) {
                out.force_n = [f.force_fl, f.force_fr, f.force_rl, f.force_rr];
            } else {
                all = false;
            }
            if let (true, Some(v)) = (self.rx[VALVE].is_valid(), self.valve) {
                out.valve = [v.valve_fl, v.valve_fr, v.valve_rl, v.valve_rr];
            } else {
                all = false;
            }
            if let (true, Some(a)) = (self.rx[ABS].is_valid(), self.abs) {
                out.abs_pressure_kpa = [
                    a.pressure_cmd_fl,
                    a.pressure_cmd_fr,
                    a.pressure_cmd_rl,
                    a.pressure_cmd_rr,
                ];
                out.abs_modulating = [
                    a.abs_active_fl,
                    a.abs_active_fr,
                    a.abs_active_rl,
                    a.abs_active_rr,
                ];
            } else {
                all = false;
            }
        }
        self.state = if hb && all {
            FallbackState::Normal
        } else if hb {
            FallbackState::PassiveInvalidCommand
        } else if self.ever_valid {
            FallbackState::PassiveHeartbeatLost
        } else {
            FallbackState::Init
        };
        out
    }

    /// The fallback state as of the last [`ActuatorEcu::poll`].
    #[must_use]
    pub fn state(&self) -> FallbackState {
        self.state
    }

    /// The ACTUATOR_STATUS content.
    #[must_use]
    pub fn status(&self) -> ActuatorStatus {
        let hb = self.heartbeat_ok();
        let s = |i: usize| self.rx[i].stats;
        let sum = |f: fn(&chassis_can::e2e::E2eStats) -> u32| -> u8 {
            #[allow(clippy::cast_possible_truncation)]
            let v = (0..4).map(|i| f(&s(i))).fold(0u32, u32::wrapping_add) as u8;
            v
        };
        ActuatorStatus {
            fallback_state: self.state,
            accepted_force: hb && self.rx[FORCE].is_valid() && self.force.is_some(),
            accepted_valve: hb && self.rx[VALVE].is_valid() && self.valve.is_some(),
            accepted_abs: hb && self.rx[ABS].is_valid() && self.abs.is_some(),
            heartbeat_ok: hb,
            crc_errors: sum(|x| x.crc_errors),
            counter_errors: sum(|x| x.repeated.wrapping_add(x.jumps)),
            timeout_events: sum(|x| x.timeouts),
        }
    }
}

/// One frame leaving the virtual ECU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutFrame {
    /// CAN ID.
    pub id: u16,
    /// Payload.
    pub payload: Payload,
    /// Earliest send time, ns (for delayed frames).
    pub send_at_ns: u64,
}

/// Applies bus faults to outgoing frames and logs each fault when it starts and ends.
#[derive(Debug, Clone, Default)]
pub struct FaultInjector {
    faults: Vec<(BusFault, Option<u16>)>,
    active: Vec<bool>,
    frozen: Vec<Option<Payload>>,
    /// The last genuine frames of each `inject` fault's message, newest last (for replays).
    history: Vec<VecDeque<Payload>>,
    delayed: VecDeque<OutFrame>,
    /// Human-readable log of fault starts and ends: (time s, text).
    pub log: Vec<(f64, String)>,
    /// Frames affected, per fault.
    pub affected: Vec<u64>,
}

impl FaultInjector {
    /// An injector for these faults (message names already checked by the scenario loader).
    #[must_use]
    pub fn new(faults: &[BusFault]) -> Self {
        let faults: Vec<(BusFault, Option<u16>)> = faults
            .iter()
            .map(|f| {
                let id = f
                    .message
                    .as_deref()
                    .and_then(chassis_can::messages::by_name)
                    .map(|d| d.id);
                (f.clone(), id)
            })
            .collect();
        let n = faults.len();
        Self {
            faults,
            active: vec![false; n],
            frozen: vec![None; n],
            history: vec![VecDeque::new(); n],
            delayed: VecDeque::new(),
            log: Vec::new(),
            affected: vec![0; n],
        }
    }

    fn describe(f: &BusFault) -> String {
        let what = serde_json::to_value(f.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        match (&f.message, f.delay_s) {
            (Some(m), Some(d)) => format!("{what} {m} by {d} s"),
            (Some(m), None) => format!("{what} {m}"),
            (None, _) => what,
        }
    }

    /// Updates which faults are active at `t_s` (logging starts and ends).
    pub fn update(&mut self, t_s: f64) {
        for (i, (f, _)) in self.faults.iter().enumerate() {
            let on = t_s >= f.start_s && f.end_s.is_none_or(|e| t_s < e);
            if on != self.active[i] {
                self.active[i] = on;
                let verb = if on { "start" } else { "end" };
                self.log
                    .push((t_s, format!("fault {verb}: {}", Self::describe(f))));
                if !on {
                    self.frozen[i] = None;
                }
            }
        }
    }

    /// Passes a frame through the active faults; appends what is to be sent to `out`.
    pub fn process(&mut self, id: u16, mut payload: Payload, now_ns: u64, out: &mut Vec<OutFrame>) {
        let mut copies = 1;
        let mut send_at = now_ns;
        let mut inject = None;
        for (i, (f, fid)) in self.faults.iter().enumerate() {
            if !self.active[i] || (f.kind != BusFaultKind::Silent && *fid != Some(id)) {
                continue;
            }
            self.affected[i] += 1;
            match f.kind {
                BusFaultKind::Drop | BusFaultKind::Stop | BusFaultKind::Silent => copies = 0,
                BusFaultKind::Duplicate => copies = 2,
                BusFaultKind::Delay => {
                    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                    let d = (f.delay_s.unwrap_or(0.0) * 1e9) as u64;
                    send_at = now_ns + d;
                }
                BusFaultKind::CorruptCrc => {
                    // A transmission error: one bit of the first application signal flipped
                    // (its middle bit, so the value stays decodable but is clearly wrong),
                    // the CRC left as sent. Only the CRC check can catch this one.
                    if let Some(def) = chassis_can::messages::by_id(u32::from(id))
                        && let Some(sig) = def.signals.iter().find(|s| !def.is_e2e_signal(s))
                    {
                        let raw = sig.raw_bits(&payload.data);
                        sig.set_raw_bits(&mut payload.data, raw ^ (1u64 << (sig.size / 2)));
                    }
                }
                BusFaultKind::CorruptCounter => {
                    if let Some(e2e) =
                        chassis_can::messages::by_id(u32::from(id)).and_then(|d| d.e2e)
                    {
                        // A sender whose counter is wrong on every frame: the n-th affected
                        // frame carries counter + 5·n (a jump of 5, then of 6 from one frame
                        // to the next), with a CRC that matches it: only the counter check
                        // can catch these.
                        let c = e2e.counter.raw_bits(&payload.data);
                        e2e.seal(&mut payload, c + 5 * self.affected[i]);
                    }
                }
                BusFaultKind::Freeze => {
                    payload = *self.frozen[i].get_or_insert(payload);
                }
                BusFaultKind::Inject => inject = Some(i),
            }
        }
        let mut frames = vec![payload; copies];
        if let Some(i) = inject
            && copies > 0
            && let Some(def) = chassis_can::messages::by_id(u32::from(id))
        {
            let history = &mut self.history[i];
            frames.extend(forgeries(def, &payload, history, self.affected[i]));
            if history.len() == 16 {
                history.pop_front();
            }
            history.push_back(payload);
        }
        // Genuine and forged frames alike go out now, or together when a delay is due.
        for payload in frames {
            let f = OutFrame {
                id,
                payload,
                send_at_ns: send_at,
            };
            if send_at > now_ns {
                self.delayed.push_back(f);
            } else {
                out.push(f);
            }
        }
    }

    /// Releases delayed frames whose time has come.
    pub fn release(&mut self, now_ns: u64, out: &mut Vec<OutFrame>) {
        while let Some(f) = self.delayed.front() {
            if f.send_at_ns > now_ns {
                break;
            }
            out.push(*f);
            self.delayed.pop_front();
        }
    }
}

/// The non-genuine frames that follow a genuine frame under an `inject` fault (see
/// [`BusFaultKind::Inject`]); `history` holds the earlier genuine frames, newest last, and `n`
/// counts the genuine frames so far (it picks the replayed frame's age).
fn forgeries(
    def: &chassis_can::MessageDef,
    genuine: &Payload,
    history: &VecDeque<Payload>,
    n: u64,
) -> Vec<Payload> {
    let Some(e2e) = def.e2e else {
        return Vec::new();
    };
    let modulus = u64::from(e2e.counter_modulus());
    let c = e2e.counter.raw_bits(&genuine.data);
    // Wild values: every application signal at half its range's far end, alternating sides.
    let mut wild = *genuine;
    for sig in def.signals.iter().filter(|s| !def.is_e2e_signal(s)) {
        let far = if n.is_multiple_of(2) || sig.min >= 0.0 {
            sig.max
        } else {
            sig.min
        };
        if let Ok(raw) = sig.raw_for(0.5 * far) {
            #[allow(clippy::cast_sign_loss, clippy::cast_possible_truncation)]
            sig.set_raw_bits(&mut wild.data, raw as u64);
        }
    }
    let with_counter = |counter: u64| {
        let mut p = wild;
        e2e.seal(&mut p, counter);
        p
    };
    let mut out = vec![
        with_counter(c),               // repeated counter
        with_counter(c + 5),           // a jump ahead ...
        with_counter(c + 6),           // ... and the next one after it
        with_counter(c + modulus - 1), // going back ...
        with_counter(c),               // ... to the genuine frame's counter
    ];
    // An exact replay of a genuine frame 1..=13 frames old (older ones would look like +1 or
    // +2: E2E profile 1 carries no time); the oldest one kept while fewer are.
    #[allow(clippy::cast_possible_truncation)]
    let back = (n % 13) as usize + 1;
    if let Some(old) = history.get(history.len().saturating_sub(back)) {
        out.push(*old);
    }
    // A bad CRC: wild values under the next counter, the genuine frame's CRC.
    let mut bad = with_counter(c + 1);
    let genuine_crc = e2e.crc.raw_bits(&genuine.data);
    let own = e2e.crc.raw_bits(&bad.data);
    e2e.crc.set_raw_bits(
        &mut bad.data,
        if genuine_crc == own {
            own ^ 1
        } else {
            genuine_crc
        },
    );
    out.push(bad);
    // A short frame: wild values under the next counter with a matching CRC, one byte short.
    let mut short = with_counter(c + 1);
    short.len = short.len.saturating_sub(1);
    out.push(short);
    out
}

/// One row of the actuator ECU's per-step log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EcuRow {
    /// The ECU's fallback state after this step's poll.
    pub state: FallbackState,
    /// Heartbeat valid and Active/Degraded.
    pub heartbeat_ok: bool,
    /// Force command accepted.
    pub accepted_force: bool,
    /// The ECU's clock at the poll, s (plant time in lockstep, the monotonic clock in real time).
    pub clock_s: f64,
    /// The ECU's clock when the last valid heartbeat arrived, s (NaN: none yet).
    pub last_heartbeat_s: f64,
    /// Age of the latest valid ACTUATOR_FORCE_CMD at the poll, s (NaN: none yet).
    pub command_age_s: f64,
    /// Force the FL actuator follows, N.
    pub force_fl_n: f64,
}

/// Columns [`VirtualEcu::truth_csv`] appends to the plant's truth log.
pub const ECU_LOG_COLUMNS: [&str; 6] = [
    "ecu_state",
    "ecu_heartbeat_ok",
    "ecu_accepted_force",
    "ecu_clock_s",
    "ecu_last_heartbeat_s",
    "ecu_command_age_s",
];

/// Freshness of the daemon's force commands, judged per plant step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct CommandFreshness {
    /// Steps judged: from the first valid ACTUATOR_FORCE_CMD on.
    pub steps: u64,
    /// Steps whose latest valid force command was older than one loop period (missing or late).
    pub late: u64,
    /// `late / steps`.
    pub late_fraction: f64,
    /// Median command age at the poll, s.
    pub age_p50_s: f64,
    /// 99th percentile, s.
    pub age_p99_s: f64,
    /// Largest, s.
    pub age_max_s: f64,
}

/// What the virtual ECU does on the bus each plant step, shared by the `vecu` program and the
/// in-process harnesses so both take the same frame path: publish step k's sensor frames (E2E
/// protected, at their DBC cycle times), `ACTUATOR_STATUS` on its cycle and `PLANT_SYNC`
/// (every step in lockstep, on its cycle otherwise), all through the bus faults; feed every
/// received frame to the actuator ECU; poll it and apply its commands to the plant.
#[derive(Debug)]
pub struct VirtualEcu {
    ecu: ActuatorEcu,
    injector: FaultInjector,
    senders: [chassis_can::e2e::E2eSender; 16],
    frames: crate::scenario::SensorFrames,
    status_every: u64,
    sync_every: u64,
    dt_ns: u64,
    log: Vec<EcuRow>,
    ages_ns: Vec<u64>,
    late: u64,
}

impl VirtualEcu {
    /// A virtual ECU for steps of `dt_ns`; `lockstep` sends `PLANT_SYNC` every step.
    #[must_use]
    pub fn new(dt_ns: u64, faults: &[BusFault], config: EcuConfig, lockstep: bool) -> Self {
        let dt_ns = dt_ns.max(1);
        let every = |def: &MessageDef| (u64::from(def.cycle_time_ms) * 1_000_000 / dt_ns).max(1);
        Self {
            ecu: ActuatorEcu::new(config),
            injector: FaultInjector::new(faults),
            senders: [chassis_can::e2e::E2eSender::new(); 16],
            frames: crate::scenario::SensorFrames::default(),
            status_every: every(&chassis_can::messages::ACTUATOR_STATUS),
            sync_every: if lockstep {
                1
            } else {
                every(&chassis_can::messages::PLANT_SYNC)
            },
            dt_ns,
            log: Vec::new(),
            ages_ns: Vec::new(),
            late: 0,
        }
    }

    /// The actuator ECU.
    #[must_use]
    pub fn ecu(&self) -> &ActuatorEcu {
        &self.ecu
    }

    /// The fault injector (its log and counts).
    #[must_use]
    pub fn injector(&self) -> &FaultInjector {
        &self.injector
    }

    fn encode(
        &mut self,
        msg: &chassis_can::messages::AnyMessage,
    ) -> Result<Payload, chassis_can::CodecError> {
        let def = msg.def();
        let slot = chassis_can::messages::ALL
            .iter()
            .position(|d| d.id == def.id)
            .unwrap_or(0)
            .min(self.senders.len() - 1);
        let mut p = msg.encode()?;
        self.senders[slot].protect(def, &mut p)?;
        Ok(p)
    }

    /// Step `runner.tick()`: samples the sensors and appends the frames to send now (after
    /// the bus faults, delayed frames whose time has come included) to `out`, `PLANT_SYNC`
    /// after the sensor frames.
    ///
    /// # Errors
    /// A value the DBC cannot carry (a sensor model bug).
    pub fn publish(
        &mut self,
        runner: &mut crate::scenario::Runner<'_>,
        now_ns: u64,
        out: &mut Vec<OutFrame>,
    ) -> Result<(), chassis_can::CodecError> {
        use chassis_can::messages::{AnyMessage, PLANT_SYNC, PlantSync};
        let k = runner.tick() as u64;
        runner.sense(&mut self.frames);
        self.injector.update(runner.time());
        for i in 0..self.frames.fresh.len() {
            if self.frames.fresh[i]
                && let Some(m) = self.frames.latest[i]
            {
                let p = self.encode(&m)?;
                self.injector
                    .process(crate::sensors::SENSOR_MESSAGES[i].id, p, now_ns, out);
            }
        }
        if k.is_multiple_of(self.status_every) {
            let p = self.encode(&AnyMessage::ActuatorStatus(self.ecu.status()))?;
            self.injector
                .process(chassis_can::messages::ACTUATOR_STATUS.id, p, now_ns, out);
        }
        if k.is_multiple_of(self.sync_every) {
            #[allow(clippy::cast_possible_truncation)]
            let p = self.encode(&AnyMessage::PlantSync(PlantSync { step: k as u32 }))?;
            self.injector.process(PLANT_SYNC.id, p, now_ns, out);
        }
        self.injector.release(now_ns, out);
        Ok(())
    }

    /// A frame received from the bus at `now_ns` (the ECU's clock).
    pub fn receive(&mut self, id: u32, data: &[u8], now_ns: u64) -> Option<Verdict> {
        self.ecu.on_frame(id, data, now_ns, now_ns)
    }

    /// Polls the actuator ECU at `now_ns`, applies its commands to the plant for the coming
    /// step and logs the step. Does not advance the plant.
    pub fn actuate(&mut self, runner: &mut crate::scenario::Runner<'_>, now_ns: u64) -> Commands {
        let cmd = self.ecu.poll(now_ns);
        let st = self.ecu.status();
        #[allow(clippy::cast_precision_loss)]
        let s = |ns: u64| ns as f64 / 1e9;
        let age = self.ecu.last_force_ns().map(|t| now_ns.saturating_sub(t));
        if let Some(a) = age {
            if a > self.dt_ns {
                self.late += 1;
            }
            self.ages_ns.push(a);
        }
        self.log.push(EcuRow {
            state: st.fallback_state,
            heartbeat_ok: st.heartbeat_ok,
            accepted_force: st.accepted_force,
            clock_s: s(now_ns),
            last_heartbeat_s: self.ecu.last_heartbeat_ns().map_or(f64::NAN, s),
            command_age_s: age.map_or(f64::NAN, s),
            force_fl_n: cmd.force_n[0],
        });
        runner.apply(&cmd);
        cmd
    }

    /// The per-step log of the actuator ECU.
    #[must_use]
    pub fn log(&self) -> &[EcuRow] {
        &self.log
    }

    /// How fresh the daemon's force commands were, over the steps since the first one.
    #[must_use]
    pub fn freshness(&self) -> CommandFreshness {
        let mut ages = self.ages_ns.clone();
        ages.sort_unstable();
        #[allow(
            clippy::cast_precision_loss,
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss
        )]
        let q = |p: f64| -> f64 {
            if ages.is_empty() {
                return 0.0;
            }
            let i = ((p * ages.len() as f64).ceil() as usize).clamp(1, ages.len()) - 1;
            ages[i] as f64 / 1e9
        };
        let steps = ages.len() as u64;
        #[allow(clippy::cast_precision_loss)]
        CommandFreshness {
            steps,
            late: self.late,
            late_fraction: if steps == 0 {
                0.0
            } else {
                self.late as f64 / steps as f64
            },
            age_p50_s: q(0.5),
            age_p99_s: q(0.99),
            age_max_s: q(1.0),
        }
    }

    /// The plant's truth log as CSV with the ECU's per-step columns ([`ECU_LOG_COLUMNS`])
    /// appended, one row per step.
    #[must_use]
    pub fn truth_csv(&self, log: &crate::scenario::TickLog) -> String {
        let mut s = crate::scenario::TickLog::header();
        for c in ECU_LOG_COLUMNS {
            s.push(',');
            s.push_str(c);
        }
        s.push('\n');
        for (r, e) in log.rows.iter().zip(&self.log) {
            for (i, v) in r.iter().enumerate() {
                if i > 0 {
                    s.push(',');
                }
                s.push_str(&v.to_string());
            }
            s.push_str(&format!(
                ",{},{},{},{},{},{}\n",
                e.state.label(),
                u8::from(e.heartbeat_ok),
                u8::from(e.accepted_force),
                e.clock_s,
                e.last_heartbeat_s,
                e.command_age_s
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use chassis_can::e2e::E2eSender;

    const MS: u64 = 1_000_000;

    struct Daemon {
        hb: E2eSender,
        force: E2eSender,
        valve: E2eSender,
        abs: E2eSender,
    }

    impl Daemon {
        fn new() -> Self {
            Self {
                hb: E2eSender::new(),
                force: E2eSender::new(),
                valve: E2eSender::new(),
                abs: E2eSender::new(),
            }
        }
        fn send(&mut self, ecu: &mut ActuatorEcu, t: u64, force: f64) {
            let hb = self
                .hb
                .encode(&ChassisdStatus {
                    mode: Mode::Active,
                    ..Default::default()
                })
                .unwrap();
            ecu.on_frame(CHASSISD_STATUS.id.into(), hb.as_slice(), t, t);
            let f = self
                .force
                .encode(&ActuatorForceCmd {
                    force_fl: force,
                    force_fr: force,
                    force_rl: force,
                    force_rr: force,
                })
                .unwrap();
            ecu.on_frame(ACTUATOR_FORCE_CMD.id.into(), f.as_slice(), t, t);
            let v = self.valve.encode(&AirValveCmd::default()).unwrap();
            ecu.on_frame(AIR_VALVE_CMD.id.into(), v.as_slice(), t, t);
            let a = self.abs.encode(&AbsCmd::default()).unwrap();
            ecu.on_frame(ABS_CMD.id.into(), a.as_slice(), t, t);
        }
    }

    #[test]
    fn commands_apply_only_with_a_valid_heartbeat_and_revert_within_the_timeout() {
        let cfg = EcuConfig::default();
        let mut ecu = ActuatorEcu::new(cfg);
        let mut d = Daemon::new();
        assert_eq!(ecu.poll(0).force_n, [0.0; 4]);
        assert_eq!(ecu.state(), FallbackState::Init);
        let mut t = 0;
        for _ in 0..5 {
            d.send(&mut ecu, t, 1000.0);
            t += 2 * MS;
        }
        assert_eq!(ecu.poll(t).force_n, [1000.0; 4]);
        assert_eq!(ecu.state(), FallbackState::Normal);
        assert!(ecu.status().heartbeat_ok && ecu.status().accepted_force);
        // The daemon dies at t: actuators hold until the 10 ms timeout, then go passive.
        let last = t - 2 * MS;
        assert_eq!(
            ecu.poll(last + cfg.heartbeat_timeout_ns()).force_n,
            [1000.0; 4]
        );
        let cmd = ecu.poll(last + cfg.heartbeat_timeout_ns() + 1);
        assert_eq!(cmd, Commands::default());
        assert_eq!(ecu.state(), FallbackState::PassiveHeartbeatLost);
        // Heartbeat and force (10 ms) have timed out; valve (50 ms) and ABS (25 ms) not yet.
        assert_eq!(ecu.status().timeout_events, 2);
    }

    #[test]
    fn a_corrupted_command_is_never_applied() {
        let mut ecu = ActuatorEcu::new(EcuConfig::default());
        let mut d = Daemon::new();
        let mut t = 0;
        for _ in 0..4 {
            d.send(&mut ecu, t, 200.0);
            t += 2 * MS;
        }
        assert_eq!(ecu.poll(t).force_n, [200.0; 4]);
        // A tempting value with a wrong CRC.
        let mut evil = d
            .force
            .encode(&ActuatorForceCmd {
                force_fl: 8000.0,
                ..Default::default()
            })
            .unwrap();
        evil.data[0] ^= 1;
        let v = ecu.on_frame(ACTUATOR_FORCE_CMD.id.into(), evil.as_slice(), t, t);
        assert!(matches!(v, Some(Verdict::CrcError { .. })));
        assert_eq!(ecu.poll(t).force_n, [200.0; 4]);
        assert_eq!(ecu.status().crc_errors, 1);
    }

    #[test]
    fn a_standby_daemon_gets_no_actuation() {
        let mut ecu = ActuatorEcu::new(EcuConfig::default());
        let mut hb = E2eSender::new();
        let mut force = E2eSender::new();
        for k in 0..5u64 {
            let p = hb
                .encode(&ChassisdStatus {
                    mode: Mode::Standby,
                    ..Default::default()
                })
                .unwrap();
            ecu.on_frame(
                CHASSISD_STATUS.id.into(),
                p.as_slice(),
                k * 2 * MS,
                k * 2 * MS,
            );
            let f = force
                .encode(&ActuatorForceCmd {
                    force_fl: 500.0,
                    ..Default::default()
                })
                .unwrap();
            ecu.on_frame(
                ACTUATOR_FORCE_CMD.id.into(),
                f.as_slice(),
                k * 2 * MS,
                k * 2 * MS,
            );
        }
        assert_eq!(ecu.poll(10 * MS).force_n, [0.0; 4]);
        assert_eq!(ecu.state(), FallbackState::Init);
    }

    fn fault(kind: BusFaultKind, message: &str) -> BusFault {
        BusFault {
            kind,
            message: Some(message.into()),
            start_s: 1.0,
            end_s: Some(2.0),
            delay_s: Some(0.01),
        }
    }

    #[test]
    fn injected_faults_do_what_they_say_and_are_logged() {
        let e2e = chassis_can::messages::RIDE_HEIGHT.e2e.unwrap();
        let id = chassis_can::messages::RIDE_HEIGHT.id;
        let mut tx = E2eSender::new();
        let frame = tx
            .encode(&chassis_can::messages::RideHeight::default())
            .unwrap();
        for (kind, check) in [
            (BusFaultKind::Drop, 0usize),
            (BusFaultKind::Duplicate, 2),
            (BusFaultKind::CorruptCrc, 1),
            (BusFaultKind::CorruptCounter, 1),
            (BusFaultKind::Delay, 0),
        ] {
            let mut inj = FaultInjector::new(&[fault(kind, "RIDE_HEIGHT")]);
            let mut out = Vec::new();
            inj.update(0.5);
            inj.process(id, frame, 500 * MS, &mut out);
            assert_eq!(out.len(), 1, "{kind:?} inactive before start");
            out.clear();
            inj.update(1.5);
            inj.process(id, frame, 1500 * MS, &mut out);
            assert_eq!(out.len(), check, "{kind:?}");
            match kind {
                BusFaultKind::CorruptCrc => {
                    assert!(!chassis_can::e2e::inspect(&e2e, out[0].payload.as_slice()).0);
                }
                BusFaultKind::CorruptCounter => {
                    let (ok, _, _, c) = chassis_can::e2e::inspect(&e2e, out[0].payload.as_slice());
                    assert!(ok, "CRC recomputed");
                    assert_eq!(c, 5);
                }
                BusFaultKind::Delay => {
                    inj.release(1509 * MS, &mut out);
                    assert!(out.is_empty());
                    inj.release(1510 * MS, &mut out);
                    assert_eq!(out.len(), 1);
                }
                _ => {}
            }
            inj.update(2.5);
            assert_eq!(inj.log.len(), 2, "{kind:?}: start and end logged");
            assert!(inj.log[0].1.starts_with("fault start"));
        }
    }

    #[test]
    fn corruption_changes_the_value_or_every_counter() {
        use chassis_can::messages::{BODY_IMU, BodyImu};
        let e2e = BODY_IMU.e2e.unwrap();
        let mut tx = E2eSender::new();
        let msg = BodyImu {
            heave_accel: 1.0,
            ..Default::default()
        };
        // CRC: the payload's first signal is changed (by 2^7 × 0.005 = 0.64 m/s²), CRC kept.
        let mut inj = FaultInjector::new(&[fault(BusFaultKind::CorruptCrc, "BODY_IMU")]);
        inj.update(1.5);
        let mut out = Vec::new();
        inj.process(BODY_IMU.id, tx.encode(&msg).unwrap(), 1500 * MS, &mut out);
        let (ok, ..) = chassis_can::e2e::inspect(&e2e, out[0].payload.as_slice());
        assert!(!ok);
        let sig = BODY_IMU.signal("HeaveAccel").unwrap();
        assert!((sig.physical(&out[0].payload.data) - 1.0).abs() > 0.6);
        // Counter: wrong on every frame, each a jump from the one before.
        let mut inj = FaultInjector::new(&[fault(BusFaultKind::CorruptCounter, "BODY_IMU")]);
        inj.update(1.5);
        out.clear();
        for k in 0..3u64 {
            inj.process(
                BODY_IMU.id,
                tx.encode(&msg).unwrap(),
                (1500 + 2 * k) * MS,
                &mut out,
            );
        }
        let counters: Vec<u8> = out
            .iter()
            .map(|f| chassis_can::e2e::inspect(&e2e, f.payload.as_slice()).3)
            .collect();
        // Sent with counters 1, 2, 3: carried as 1+5, 2+10, 3+15 (mod 16).
        assert_eq!(counters, [6, 12, 2]);
    }

    #[test]
    fn command_freshness_counts_steps_whose_latest_command_is_older_than_a_period() {
        let s = crate::scenario::Scenario::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../configs/scenarios/faults_full_iso_c.toml"),
        )
        .unwrap();
        let mut runner = crate::scenario::Runner::new(&s, false).unwrap();
        let mut v = VirtualEcu::new(2 * MS, &[], EcuConfig::default(), false);
        let mut force = E2eSender::new();
        let mut out = Vec::new();
        // Commands at 0, 2 and 4 ms, then none: the step at 6 ms sees a 2 ms old one (within
        // the period), the step at 8 ms a 4 ms old one (late).
        for k in 0..5u64 {
            let t = k * 2 * MS;
            out.clear();
            v.publish(&mut runner, t, &mut out).unwrap();
            if k < 3 {
                let p = force.encode(&ActuatorForceCmd::default()).unwrap();
                v.receive(ACTUATOR_FORCE_CMD.id.into(), p.as_slice(), t);
            }
            v.actuate(&mut runner, t);
            runner.advance();
        }
        let f = v.freshness();
        assert_eq!((f.steps, f.late), (5, 1));
        assert!((f.age_max_s - 0.004).abs() < 1e-12);
        assert_eq!(v.log().len(), 5);
        assert!(v.log()[4].command_age_s > 0.0039);
    }
}
