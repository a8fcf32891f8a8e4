//! Support for the integration tests: random in-range messages, and a vcan environment per test.
//!
//! vcan tests run under `scripts/vcan/run`, which exports `CHASSIS_VCAN`:
//! - `netns`: we are root on a kernel with vcan; each test gets its own network namespace with
//!   its own `vcan0`, so tests never see each other's traffic or a real interface;
//! - `iface:NAME`: use the existing, up interface NAME (no root needed; tests share it).
//!
//! Without it the vcan tests fail and say how to run them: they never skip silently.

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

use chassis_can::MessageDef;
use chassis_can::messages::AnyMessage;
use rand::Rng;

/// A message with uniformly random in-range values for every field.
///
/// # Errors
/// Only if the DBC description is inconsistent with the typed code.
pub fn random_message(
    def: &MessageDef,
    rng: &mut impl Rng,
) -> Result<AnyMessage, chassis_can::CodecError> {
    let mut values = Vec::new();
    for sig in def.signals.iter().filter(|s| !def.is_e2e_signal(s)) {
        let v = if sig.factor == 1.0 && sig.offset == 0.0 {
            // Integer-valued: a raw value in range (value-table signals pick a listed value).
            if sig.choices.is_empty() {
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let hi = sig.max as u64;
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let lo = sig.min.max(0.0) as u64;
                #[allow(clippy::cast_precision_loss)]
                let x = rng.random_range(lo..=hi) as f64;
                x
            } else {
                #[allow(clippy::cast_precision_loss)]
                let x = sig.choices[rng.random_range(0..sig.choices.len())].0 as f64;
                x
            }
        } else {
            rng.random_range(sig.min..=sig.max)
        };
        values.push(v);
    }
    AnyMessage::from_values(def, &values)
}

/// A bus for one test.
#[derive(Debug)]
pub struct Vcan {
    netns: Option<String>,
    iface: String,
    /// A scratch directory for this test's files (logs, captures).
    pub dir: PathBuf,
}

static NEXT: AtomicU32 = AtomicU32::new(0);

fn run(cmd: &mut Command) -> Result<(), String> {
    let out = cmd.output().map_err(|e| format!("{cmd:?}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{cmd:?} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Vcan {
    /// Sets up the bus for test `name`.
    ///
    /// # Panics
    /// When no vcan environment was provided, with a message saying how to get one.
    #[must_use]
    pub fn new(name: &str) -> Self {
        let mode = std::env::var("CHASSIS_VCAN").unwrap_or_default();
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = target_dir()
            .join("tmp/vcan-tests")
            .join(format!("{name}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the test's scratch directory");
        if mode == "netns" {
            let ns = format!("chassis-{}-{n}", std::process::id());
            let setup = run(Command::new("ip").args(["netns", "add", &ns]))
                .and_then(|()| {
                    run(Command::new("ip").args([
                        "netns", "exec", &ns, "ip", "link", "add", "dev", "vcan0", "type", "vcan",
                    ]))
                })
                .and_then(|()| {
                    run(Command::new("ip")
                        .args(["netns", "exec", &ns, "ip", "link", "set", "up", "vcan0"]))
                })
                .and_then(|()| {
                    run(Command::new("ip")
                        .args(["netns", "exec", &ns, "ip", "link", "set", "up", "lo"]))
                });
            if let Err(e) = setup {
                let _ = Command::new("ip").args(["netns", "del", &ns]).status();
                panic!("cannot set up a vcan network namespace: {e}");
            }
            Self {
                netns: Some(ns),
                iface: "vcan0".into(),
                dir,
            }
        } else if let Some(iface) = mode.strip_prefix("iface:") {
            Self {
                netns: None,
                iface: iface.to_string(),
                dir,
            }
        } else {
            panic!(
                "vcan tests need a real vcan bus: run them through `scripts/vcan/run` (native vcan \
                 when the kernel has it, else a small VM), or set CHASSIS_VCAN=iface:NAME for an \
                 existing up vcan interface NAME"
            );
        }
    }

    /// The interface name inside the test's namespace.
    #[must_use]
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// A command that runs `program` on this bus (inside the namespace when there is one).
    #[must_use]
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        match &self.netns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(program);
                c
            }
            None => Command::new(program),
        }
    }
}

/// A running `candump -L` on a test bus. Its log is written to local temporary storage (a
/// tmpfs inside the VM), since writing a line per frame to a shared filesystem is slower than
/// the bus; [`Capture::stop`] returns the frames.
#[derive(Debug)]
pub struct Capture {
    child: std::process::Child,
    path: PathBuf,
}

/// The probe frame a capture uses to know candump is listening (not in the DBC).
pub const PROBE: &str = "7FF#";

impl Capture {
    /// Stops candump and returns the captured log lines, without the probe frames.
    ///
    /// # Panics
    /// When the log cannot be read.
    #[must_use]
    pub fn stop(mut self) -> Vec<String> {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let _ = self.child.kill();
        let _ = self.child.wait();
        let text = std::fs::read_to_string(&self.path).expect("candump log");
        let _ = std::fs::remove_file(&self.path);
        text.lines()
            .filter(|l| !l.trim().is_empty() && !l.contains(PROBE))
            .map(str::to_string)
            .collect()
    }
}

impl Vcan {
    /// Starts `candump -L` on the bus with a 4 MiB receive buffer and waits until it is
    /// listening.
    ///
    /// # Panics
    /// When candump is missing or does not start within 30 s.
    #[must_use]
    pub fn capture(&self) -> Capture {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("chassis-candump-{}-{n}.log", std::process::id()));
        let child = self
            .command("stdbuf")
            .args(["-oL", "candump", "-r", "4194304", "-L", self.iface()])
            .stdout(std::fs::File::create(&path).expect("candump log file"))
            .spawn()
            .expect("candump (can-utils) must be installed: scripts/setup installs it");
        let start = std::time::Instant::now();
        loop {
            let _ = self.command("cansend").args([self.iface(), PROBE]).status();
            if std::fs::read_to_string(&path).is_ok_and(|t| t.contains(PROBE)) {
                break;
            }
            assert!(
                start.elapsed() < std::time::Duration::from_secs(30),
                "candump did not start"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        Capture { child, path }
    }
}

impl Drop for Vcan {
    fn drop(&mut self) {
        if let Some(ns) = &self.netns {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// The cargo target directory the running test executable was built into.
///
/// # Panics
/// When the executable does not sit in a cargo target directory.
#[must_use]
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe
        .parent()
        .and_then(|p| {
            if p.ends_with("deps") {
                p.parent()
            } else {
                Some(p)
            }
        })
        .expect("profile directory");
    profile_dir
        .parent()
        .expect("target directory")
        .to_path_buf()
}

/// Path of a binary of this workspace, built next to the test executable.
///
/// # Panics
/// When the binary has not been built (`cargo build --workspace --bins` first).
#[must_use]
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(|p| {
            if p.ends_with("deps") {
                p.parent()
            } else {
                Some(p)
            }
        })
        .expect("target directory");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: run `cargo build --workspace --bins` first",
        path.display()
    );
    path
}

/// The Python interpreter that has `cantools`: `CHASSIS_PYTHON`, else the project's
/// `target/py` environment made by `scripts/setup`, else `/usr/bin/python3`.
#[must_use]
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("CHASSIS_PYTHON") {
        return p.into();
    }
    let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/py/bin/python");
    if venv.exists() {
        return venv;
    }
    PathBuf::from("/usr/bin/python3")
}

/// The repository root.
#[must_use]
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// Writes a daemon configuration for this bus into the test's directory and returns its path:
/// `configs/daemon/NAME` with the vehicle and controller paths made absolute, the bus's
/// interface, a private status socket, then each `(from, to)` text replacement of `edits`.
///
/// # Panics
/// When the file cannot be read or written.
#[must_use]
pub fn daemon_config(bus: &Vcan, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let root = repo_root();
    let sock = std::env::temp_dir().join(format!(
        "chassisd-{}-{}.sock",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    let mut cfg = std::fs::read_to_string(root.join("configs/daemon").join(name))
        .expect("daemon configuration")
        .replace(
            "../vehicles/",
            &format!("{}/configs/vehicles/", root.display()),
        )
        .replace(
            "../controllers/",
            &format!("{}/configs/controllers/", root.display()),
        )
        .replace(
            "interface = \"vcan0\"",
            &format!("interface = \"{}\"", bus.iface()),
        )
        .replace("/run/chassisd/status.sock", &sock.display().to_string());
    for (from, to) in edits {
        cfg = cfg.replace(from, to);
    }
    let path = bus.dir.join(format!(
        "chassisd-{}.toml",
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&path, cfg).expect("write the daemon configuration");
    path
}

/// The status socket a daemon configuration file names (`telemetry.status_socket`).
///
/// # Panics
/// When the file cannot be read or names none.
#[must_use]
pub fn status_socket(config: &std::path::Path) -> PathBuf {
    let text = std::fs::read_to_string(config).expect("daemon configuration");
    text.lines()
        .find_map(|l| {
            let v = l
                .trim()
                .strip_prefix("status_socket")?
                .trim()
                .strip_prefix('=')?;
            Some(PathBuf::from(v.split('#').next()?.trim().trim_matches('"')))
        })
        .expect("the daemon configuration names a status socket")
}

/// The status document of the daemon running with this configuration (`chassisd status
/// --json`).
///
/// # Panics
/// When it cannot be read.
#[must_use]
pub fn daemon_status(config: &std::path::Path) -> serde_json::Value {
    let out = Command::new(workspace_bin("chassisd"))
        .args(["status", "--json", "--socket"])
        .arg(status_socket(config))
        .output()
        .expect("chassisd status");
    assert!(
        out.status.success(),
        "chassisd status: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("status JSON")
}

/// Starts `chassisd run CONFIG` on the bus, its output in `LOG` (in the test's directory),
/// and waits until its loop runs: the status socket of the configuration exists (it is bound
/// after the loop thread has started), plus 100 ms.
///
/// # Panics
/// When it cannot be started, exits, or is not up within 60 s.
#[must_use]
pub fn spawn_daemon(bus: &Vcan, config: &std::path::Path, log: &str) -> std::process::Child {
    spawn_daemon_with(bus, &workspace_bin("chassisd"), config, log)
}

/// `vecu` (the binary at `program`) on this bus: `--iface`, `--clock`, `--scenario`, `--out`;
/// callers add further options and how they run it.
#[must_use]
pub fn vecu_command(
    bus: &Vcan,
    program: &std::path::Path,
    clock: &str,
    scenario: &std::path::Path,
    out: &std::path::Path,
) -> Command {
    let mut c = bus.command(program);
    c.args(["--iface", bus.iface(), "--clock", clock, "--scenario"])
        .arg(scenario)
        .arg("--out")
        .arg(out);
    c
}

/// [`spawn_daemon`] with the `chassisd` binary at `program`.
///
/// # Panics
/// As [`spawn_daemon`].
#[must_use]
pub fn spawn_daemon_with(
    bus: &Vcan,
    program: &std::path::Path,
    config: &std::path::Path,
    log: &str,
) -> std::process::Child {
    let socket = status_socket(config);
    let _ = std::fs::remove_file(&socket);
    let log_path = bus.dir.join(log);
    let log = std::fs::File::create(&log_path).expect("daemon log file");
    let mut child = bus
        .command(program)
        .arg("run")
        .arg(config)
        .stderr(log.try_clone().expect("log file handle"))
        .stdout(log)
        .spawn()
        .expect("start chassisd");
    let start = std::time::Instant::now();
    while !socket.exists() {
        if let Ok(Some(st)) = child.try_wait() {
            panic!(
                "chassisd exited ({st}): {}",
                std::fs::read_to_string(&log_path).unwrap_or_default()
            );
        }
        assert!(
            start.elapsed() < std::time::Duration::from_secs(60),
            "chassisd did not start within 60 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(100));
    child
}

/// A JSON file.
///
/// # Panics
/// When it is missing or not JSON.
#[must_use]
pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let bytes =
        std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One numeric leaf of two JSON documents compared by [`compare_json`].
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Path of the leaf, e.g. `ride.peak_accel_mps2` or `corners[2].force_rms_n`.
    pub path: String,
    /// Value in the first document.
    pub a: f64,
    /// Value in the second.
    pub b: f64,
    /// `|a − b| / max(|a|, |b|)` (0 when both are 0).
    pub relative: f64,
}

/// Compares every leaf of two JSON documents of the same shape: numbers are returned with
/// their relative difference, any other leaf (string, bool, null) and the shape itself must
/// match exactly (`Err` names the first mismatch). Keys in `skip` are ignored at any depth.
///
/// # Errors
/// A non-numeric leaf or the structure differs.
pub fn compare_json(
    a: &serde_json::Value,
    b: &serde_json::Value,
    skip: &[&str],
) -> Result<Vec<Difference>, String> {
    fn walk(
        a: &serde_json::Value,
        b: &serde_json::Value,
        path: &str,
        skip: &[&str],
        out: &mut Vec<Difference>,
    ) -> Result<(), String> {
        use serde_json::Value;
        match (a, b) {
            (Value::Number(x), Value::Number(y)) => {
                let (x, y) = (
                    x.as_f64().unwrap_or(f64::NAN),
                    y.as_f64().unwrap_or(f64::NAN),
                );
                let scale = x.abs().max(y.abs());
                let relative = if x == y {
                    0.0
                } else if scale > 0.0 {
                    (x - y).abs() / scale
                } else {
                    f64::INFINITY
                };
                out.push(Difference {
                    path: path.to_string(),
                    a: x,
                    b: y,
                    relative,
                });
                Ok(())
            }
            (Value::Object(x), Value::Object(y)) => {
                for (k, v) in x {
                    if skip.contains(&k.as_str()) {
                        continue;
                    }
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    let w = y
                        .get(k)
                        .ok_or_else(|| format!("{p}: missing in the second"))?;
                    walk(v, w, &p, skip, out)?;
                }
                for k in y.keys() {
                    if !skip.contains(&k.as_str()) && !x.contains_key(k) {
                        return Err(format!("{path}.{k}: missing in the first"));
                    }
                }
                Ok(())
            }
            (Value::Array(x), Value::Array(y)) => {
                if x.len() != y.len() {
                    return Err(format!("{path}: {} vs {} elements", x.len(), y.len()));
                }
                for (i, (v, w)) in x.iter().zip(y).enumerate() {
                    walk(v, w, &format!("{path}[{i}]"), skip, out)?;
                }
                Ok(())
            }
            (x, y) if x == y => Ok(()),
            (x, y) => Err(format!("{path}: {x} vs {y}")),
        }
    }
    let mut out = Vec::new();
    walk(a, b, "", skip, &mut out)?;
    Ok(out)
}

/// Whether the tests run inside the vcan VM (`"vm"`) or on this machine (`"native"`).
#[must_use]
pub fn environment() -> &'static str {
    if std::env::var_os("CHASSIS_IN_VM").is_some_and(|v| v == "1") {
        "vm"
    } else {
        "native"
    }
}

/// Path of a workspace binary for a timing test: `CHASSIS_TIMING_BIN_DIR/NAME` when that is
/// set, else the newer of the release build (`target/release/NAME`) and the test's own profile
/// ([`workspace_bin`]): real-time behaviour is a property of the optimised program.
///
/// # Panics
/// When neither is built.
#[must_use]
pub fn timing_bin(name: &str) -> PathBuf {
    if let Some(dir) = std::env::var_os("CHASSIS_TIMING_BIN_DIR") {
        let p = PathBuf::from(dir).join(name);
        assert!(p.exists(), "{} is not built", p.display());
        return p;
    }
    let own = workspace_bin(name);
    let release = target_dir().join("release").join(name);
    let modified = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match (modified(&release), modified(&own)) {
        (Some(r), Some(o)) if r > o => release,
        _ => own,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compare_json_walks_every_number_and_insists_on_the_rest() {
        let a = serde_json::json!({"x": 1.0, "s": "a", "v": [1, 2.0], "skip": 5, "o": {"y": 0}});
        let b = serde_json::json!({"x": 1.5, "s": "a", "v": [1, 2.0], "skip": 6, "o": {"y": 0}});
        let d = compare_json(&a, &b, &["skip"]).unwrap();
        let mut paths: Vec<&str> = d.iter().map(|d| d.path.as_str()).collect();
        paths.sort_unstable();
        assert_eq!(paths, ["o.y", "v[0]", "v[1]", "x"]);
        let x = d.iter().find(|d| d.path == "x").unwrap();
        assert!((x.relative - 0.5 / 1.5).abs() < 1e-15);
        assert!(
            d.iter()
                .filter(|d| d.path != "x")
                .all(|d| d.relative == 0.0)
        );
        let c = serde_json::json!({"x": 1.0, "s": "b", "v": [1, 2.0], "o": {"y": 0}});
        assert!(compare_json(&a, &c, &["skip"]).unwrap_err().contains("s:"));
        let e = serde_json::json!({"x": 1.0, "s": "a", "v": [1], "o": {"y": 0}});
        assert!(compare_json(&a, &e, &["skip"]).is_err());
    }
}
