//! The shipped configurations load and plan as documented; `check-config` prints the plan and
//! the bus load; errors name the key and exit 78.

mod common;

use std::path::Path;
use std::process::Command;

use chassisd::Config;
use chassisd::config::{ClockMode, Plan, SuspensionLawKind};

fn shipped(name: &str) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs/daemon")
        .join(name);
    // The interface check needs the rig's interface; everything else is checked.
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("check_interface = true", "check_interface = false");
    Config::from_toml(&text, &path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn shipped_configurations_load_and_fit_the_bus_budget() {
    let rig = shipped("chassisd.toml");
    assert_eq!(rig.timing.rate_hz, 500);
    assert_eq!(rig.timing.clock, ClockMode::Monotonic);
    assert_eq!(rig.suspension.law, SuspensionLawKind::Skyhook);
    let load = rig.bus_load();
    // Per-tick messages at 500 Hz, ABS every 2 ticks (4 ms, never slower than its 5 ms),
    // valves every 5 (10 ms): the DBC set (516.25 kbit/s) plus 6.75 kbit/s for ABS.
    assert!(load.within_budget());
    assert!(
        (load.utilisation() - 0.523).abs() < 0.0005,
        "{}",
        load.utilisation()
    );
    let plan = Plan(&rig).to_string();
    assert!(plan.contains("bus load"));
    assert!(plan.contains("% of 1000000 bit/s (budget 60 %)"));
    let lock = shipped("lockstep-vcan.toml");
    assert_eq!(lock.timing.clock, ClockMode::CanSync);
    assert_eq!(lock.can.interface, "vcan0");
}

#[test]
fn the_loop_rate_scales_the_per_tick_messages_in_the_bus_load() {
    let base = chassisd::config::bus_load_at(500, 1_000_000).total_bits_per_second;
    let slow = chassisd::config::bus_load_at(250, 1_000_000).total_bits_per_second;
    // Six per-tick frames (five of 8 bytes, SYNC of 6): 790 bit per tick.
    // At 250 Hz the outputs ABS (5 ms) and valves (10 ms) go every 1 and 2 ticks (4, 8 ms).
    let per_tick = 790.0 * 250.0;
    assert!(base - slow > per_tick - 30_000.0 && base - slow < per_tick);
    assert!(!chassisd::config::bus_load_at(1000, 1_000_000).within_budget());
}

#[test]
fn check_config_prints_the_plan_and_errors_exit_78_naming_the_key() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("check-config");
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let good = common::BASE
        .replace(
            "../vehicles",
            &root.join("configs/vehicles").display().to_string(),
        )
        .replace(
            "../controllers",
            &root.join("configs/controllers").display().to_string(),
        );
    let ok = dir.join("ok.toml");
    std::fs::write(&ok, &good).unwrap();
    let bin = env!("CARGO_BIN_EXE_chassisd");
    let out = Command::new(bin)
        .arg("check-config")
        .arg(&ok)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "ACTUATOR_FORCE_CMD",
        "every 1 tick",
        "bus load",
        "total",
        "required inputs",
    ] {
        assert!(text.contains(needle), "plan lacks {needle}:\n{text}");
    }
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, good.replace("rate_hz = 500", "rate_hz = 5000")).unwrap();
    let out = Command::new(bin)
        .arg("check-config")
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78));
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("loop.rate_hz = 5000") && err.contains("100..=1000"),
        "{err}"
    );
}

fn load_text(text: &str) -> Result<Config, chassisd::ConfigError> {
    Config::from_toml(text, &common::source())
}

/// The latency bench's configuration: PID at 1 kHz on a bus that carries only PLANT_SYNC and
/// BODY_IMU. The budget is the computed one, not bypassed: the same file with the whole DBC
/// set on the bus is refused.
#[test]
fn pid_bench_configuration_fits_the_budget_only_with_its_narrow_message_set() {
    let bench = shipped("bench-pid-1khz.toml");
    assert_eq!(bench.timing.rate_hz, 1000);
    assert_eq!(bench.timing.clock, ClockMode::CanSync);
    assert_eq!(bench.suspension.law, SuspensionLawKind::Pid);
    let pid = bench.suspension.pid.expect("PID parameters");
    assert_eq!((pid.kp, pid.ki, pid.kd), (3000.0, 2000.0, 0.0));
    // Hand computation (55 + 10·dlc bits per frame): every 1 ms SYNC 115 + BODY_IMU,
    // ACTUATOR_FORCE_CMD, CHASSISD_STATUS 3 × 135; ABS_CMD 135 every 5 ms; AIR_VALVE_CMD 115
    // every 10 ms.
    let expected = (115.0 + 3.0 * 135.0) * 1000.0 + 135.0 * 200.0 + 115.0 * 100.0;
    let load = bench.bus_load();
    assert!(
        (load.total_bits_per_second - expected).abs() < 1e-6,
        "{}",
        load.total_bits_per_second
    );
    assert_eq!(load.messages.len(), 6);
    assert!(load.within_budget());
    let plan = Plan(&bench).to_string();
    assert!(plan.contains("55.9 % of 1000000 bit/s"), "{plan}");
    assert!(plan.contains("can.inputs): PLANT_SYNC, BODY_IMU"), "{plan}");

    // The same file with every plant message on the bus does not fit.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/daemon/bench-pid-1khz.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("check_interface = true", "check_interface = false")
        .replace("inputs = [\"PLANT_SYNC\", \"BODY_IMU\"]", "");
    let err = Config::from_toml(&text, &path).unwrap_err().to_string();
    assert!(
        err.contains("loop.rate_hz = 1000 needs") && err.contains("over the 60 % budget"),
        "{err}"
    );
}

const PID: &str = r#"
[suspension.pid]
kp = 3000.0
ki = 100.0
"#;

fn pid_config(extra: &str) -> String {
    let base = common::BASE.replace(
        "law = \"skyhook\"\nskyhook_file = \"../controllers/skyhook_active.toml\"",
        "law = \"pid\"",
    );
    format!("{base}\n{extra}")
}

#[test]
fn pid_law_loads_with_its_limits_narrowed_to_the_gate() {
    let c = load_text(&pid_config(PID)).unwrap();
    let p = c.suspension.pid.unwrap();
    // The file's limits are open (±inf by default): narrowed to limits.force_max_n.
    assert_eq!((p.output_min, p.output_max), (-3000.0, 3000.0));
    // Narrower limits of its own are kept.
    let c = load_text(&pid_config(&format!(
        "{PID}output_min = -500.0\noutput_max = 800.0"
    )))
    .unwrap();
    let p = c.suspension.pid.unwrap();
    assert_eq!((p.output_min, p.output_max), (-500.0, 800.0));
    // From a file of the controllers' PidConfig (seed 004's root-locus gains).
    let c = load_text(&pid_config("").replace(
        "law = \"pid\"",
        "law = \"pid\"\npid_file = \"../controllers/pid_seed004_root_locus.toml\"",
    ));
    let c = c.unwrap_or_else(|e| panic!("{e}"));
    let p = c.suspension.pid.unwrap();
    assert_eq!((p.kp, p.ki, p.kd), (1.5, 10.0, 0.1));
}

#[test]
fn pid_and_bus_set_errors_name_the_key() {
    let cases: [(String, &str); 9] = [
        (
            pid_config("[suspension.pid]\nkp = -1.0"),
            "suspension.pid.kp: must be finite and >= 0",
        ),
        (
            pid_config("[suspension.pid]\nkp = 1.0\nderivative_filter_s = -0.1"),
            "suspension.pid.derivative_filter_s",
        ),
        (
            pid_config(""),
            "suspension.pid_file: law = \"pid\" needs pid_file",
        ),
        (
            format!("{}\n{PID}", common::BASE),
            "suspension.law: PID parameters given but law = \"skyhook\"",
        ),
        (
            pid_config(&format!(
                "{PID}\n[suspension.skyhook.front]\nc_sky_ns_per_m = 1.0\n[suspension.skyhook.rear]\nc_sky_ns_per_m = 1.0"
            )),
            "suspension.law: skyhook parameters given but law = \"pid\"",
        ),
        (
            pid_config(PID).replace("arm_ms = 10", "arm_ms = 10\nrequired = [\"RIDE_HEIGHT\"]"),
            "law = \"pid\" needs BODY_IMU among the required inputs",
        ),
        (
            pid_config(PID).replace(
                "check_interface = false",
                "check_interface = false\ninputs = [\"BODY_IMU\", \"NOPE\"]",
            ),
            "can.inputs = \"NOPE\" is not allowed",
        ),
        (
            pid_config(PID).replace(
                "check_interface = false",
                "check_interface = false\ninputs = [\"BODY_IMU\"]",
            ),
            "can.inputs: supervisor.required needs RIDE_HEIGHT, which is not listed",
        ),
        (
            pid_config(PID)
                .replace(
                    "check_interface = false",
                    "check_interface = false\ninputs = [\"BODY_IMU\"]",
                )
                .replace("clock = \"monotonic\"", "clock = \"can-sync\""),
            "can.inputs: clock = \"can-sync\" needs PLANT_SYNC, which is not listed",
        ),
    ];
    for (text, want) in cases {
        let err = load_text(&text).unwrap_err().to_string();
        assert!(err.contains(want), "want {want:?}, got {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
    }
}

/// [`common::BASE`] on the braking car with the PID slip ABS of `params` (a path) and the
/// gate's ABS slew `slew` kPa/ms.
fn pid_abs_config(params: &str, slew: f64) -> String {
    format!(
        "{}\n[abs]\nlaw = \"pid-slip\"\nparams_file = \"{params}\"\n",
        common::BASE
            .replace("seed001_full.toml", "seed000_air_full.toml")
            .replace(
                "force_slew_n_per_ms = 500.0",
                &format!("force_slew_n_per_ms = 500.0\nabs_pressure_slew_kpa_per_ms = {slew:?}"),
            )
    )
}

#[test]
fn a_rule_based_abs_rate_above_the_safety_gate_slew_is_refused_naming_the_rate() {
    let rule = |slew: f64| {
        pid_abs_config("../controllers/abs_rule_based.toml", slew)
            .replace("law = \"pid-slip\"", "law = \"rule-based\"")
    };
    // The shipped rule-based ABS: build 140, slow build 46, release 160 kPa/ms. It loads under
    // the default 200 kPa/ms gate and at a gate of exactly its fastest rate.
    let c = load_text(&rule(200.0)).unwrap_or_else(|e| panic!("{e}"));
    let r = c.abs.rule.expect("rule-based ABS parameters");
    assert_eq!(r.release_rate_kpa_per_s, 160_000.0);
    load_text(&rule(160.0)).unwrap_or_else(|e| panic!("{e}"));
    // Slower than the release rate: refused, naming it.
    let err = load_text(&rule(150.0)).unwrap_err().to_string();
    assert_eq!(err.lines().count(), 1, "{err}");
    for needle in [
        "abs.params_file",
        "release_rate_kpa_per_s = 160000 kPa/s",
        "limits.abs_pressure_slew_kpa_per_ms = 150 kPa/ms",
    ] {
        assert!(err.contains(needle), "lacks {needle:?}: {err}");
    }
    // Slower than the build rate too: the first rate over the gate is named.
    let err = load_text(&rule(100.0)).unwrap_err().to_string();
    assert!(err.contains("build_rate_kpa_per_s = 140000 kPa/s"), "{err}");
}

#[test]
fn a_pid_abs_rate_above_the_safety_gate_slew_is_refused_naming_both_keys() {
    let seed = "../controllers/abs_pid_seed000.toml";
    // The shipped PID ABS limits its command to 200 kPa/ms, the gate's default: it loads, and
    // at a gate of exactly its rate too.
    let c = load_text(&pid_abs_config(seed, 200.0)).unwrap_or_else(|e| panic!("{e}"));
    let rate = c
        .abs
        .pid
        .expect("PID ABS parameters")
        .pressure_rate_kpa_per_s;
    assert_eq!(rate, 200_000.0);
    assert_eq!(c.limits.abs_pressure_slew_kpa_per_s, rate);
    // A gate slower than the law's rate limit: refused, naming both keys and both values.
    let err = load_text(&pid_abs_config(seed, 150.0))
        .unwrap_err()
        .to_string();
    assert_eq!(err.lines().count(), 1, "{err}");
    for needle in [
        "abs.params_file",
        "pressure_rate_kpa_per_s = 200000 kPa/s",
        "limits.abs_pressure_slew_kpa_per_ms = 150 kPa/ms",
    ] {
        assert!(err.contains(needle), "lacks {needle:?}: {err}");
    }
    // A law with no rate limit of its own (0) believes every step applied: refused too.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("abs-rate");
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text =
        std::fs::read_to_string(root.join("configs/controllers/abs_pid_seed000.toml")).unwrap();
    assert!(text.contains("pressure_rate_kpa_per_s = 200000.0"));
    let unlimited = dir.join("abs_pid_unlimited.toml");
    std::fs::write(
        &unlimited,
        text.replace(
            "pressure_rate_kpa_per_s = 200000.0",
            "pressure_rate_kpa_per_s = 0.0",
        ),
    )
    .unwrap();
    let err = load_text(&pid_abs_config(&unlimited.display().to_string(), 200.0))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("pressure_rate_kpa_per_s = 0 (no rate limit)")
            && err.contains("limits.abs_pressure_slew_kpa_per_ms = 200 kPa/ms"),
        "{err}"
    );

    // Through the binary: exit 78 with the one-line error.
    let cfg = dir.join("slow_gate.toml");
    let abs_root = |t: String| {
        t.replace(
            "../vehicles",
            &root.join("configs/vehicles").display().to_string(),
        )
        .replace(
            "../controllers",
            &root.join("configs/controllers").display().to_string(),
        )
    };
    std::fs::write(&cfg, abs_root(pid_abs_config(seed, 150.0))).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_chassisd"))
        .arg("check-config")
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(
        err.contains("pressure_rate_kpa_per_s")
            && err.contains("limits.abs_pressure_slew_kpa_per_ms"),
        "{err}"
    );
    let ok = dir.join("gate_at_rate.toml");
    std::fs::write(&ok, abs_root(pid_abs_config(seed, 200.0))).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_chassisd"))
        .arg("check-config")
        .arg(&ok)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every file the daemon makes at start is checked when the configuration loads (so by
/// `check-config` too): a path it cannot use is exit 78 naming the key and the path, before
/// anything opens. A missing status-socket directory is made at start (as systemd's
/// `RuntimeDirectory=` would), so it passes when it can be made.
#[test]
fn status_socket_and_recording_paths_are_checked_before_the_start() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("output-paths");
    std::fs::create_dir_all(&dir).unwrap();
    let a_file = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
    let bad = [
        (
            format!("status_socket = \"{}/x/status.sock\"", a_file.display()),
            "telemetry.status_socket",
            "is not a directory",
        ),
        (
            format!("status_socket = \"{}\"", dir.display()),
            "telemetry.status_socket",
            "is a directory",
        ),
        (
            format!("status_socket = \"{}\"", a_file.display()),
            "telemetry.status_socket",
            "is not a socket",
        ),
        (
            "record_file = \"\"".to_string(),
            "telemetry.record_file",
            "names a directory",
        ),
        (
            format!("record_file = \"{}\"", dir.display()),
            "telemetry.record_file",
            "is a directory",
        ),
        (
            format!("record_file = \"{}/missing/ticks.csv\"", dir.display()),
            "telemetry.record_file",
            "does not exist",
        ),
        (
            "record_file = \"a\\u0000b\"".to_string(),
            "telemetry.record_file",
            "NUL",
        ),
    ];
    for (line, key, problem) in &bad {
        let text = format!("{}\n[telemetry]\n{line}\n", common::BASE);
        let err = load_text(&text).unwrap_err();
        let msg = err.to_string();
        assert_eq!(chassisd::Error::from(err).exit_code(), 78);
        assert!(msg.contains(key) && msg.contains(problem), "{line}: {msg}");
    }
    // A status socket whose directory does not exist yet, and a recording beside it.
    let missing = dir.join(format!("run-{}", std::process::id()));
    let text = format!(
        "{}\n[telemetry]\nstatus_socket = \"{}/chassisd/status.sock\"\nrecord_file = \"{}/ticks.csv\"\n",
        common::BASE,
        missing.display(),
        dir.display()
    );
    let c = load_text(&text).unwrap();
    assert!(c.telemetry.status_socket.is_some());
    assert!(!missing.exists(), "checking makes nothing");
}

/// `timeouts.bad_to_invalid` is gone (a rejected frame never invalidates an input): a file
/// that still sets it is refused with the reason, not silently accepted.
#[test]
fn the_removed_bad_to_invalid_key_is_refused_with_its_reason() {
    let text = format!("{}\n[timeouts]\nbad_to_invalid = 2\n", common::BASE);
    let msg = load_text(&text).unwrap_err().to_string();
    assert!(
        msg.contains("timeouts.bad_to_invalid") && msg.contains("rejected frame"),
        "{msg}"
    );
}

/// The E2E defaults the DBC's top comment states for chassisd: timeout after 3 cycle times
/// (at least a cycle plus a loop period), 3 accepted frames to be valid, one lost frame.
#[test]
fn the_receive_defaults_are_the_ones_the_dbc_states() {
    let comment = chassis_can::bus_comment();
    let n: u64 = comment
        .split("chassisd default ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|d| d.parse().ok())
        .expect("the DBC states chassisd's timeout default");
    let c = load_text(common::BASE).unwrap();
    let period = c.timing.period_ns;
    for input in chassisd::io::Input::ALL {
        let def = input.def();
        let e = c.e2e[input as usize];
        let cycle = if chassis_can::busload::per_tick(def) {
            period
        } else {
            u64::from(def.cycle_time_ms) * 1_000_000
        };
        assert_eq!(
            e.timeout_ns,
            (n * cycle).max(cycle + period),
            "{}",
            def.name
        );
        assert_eq!(e.max_age_ns, 2 * cycle + period, "{}", def.name);
        assert_eq!(
            (e.good_to_valid, e.max_delta_counter),
            (3, 2),
            "{}",
            def.name
        );
    }
}
