//! Sweeps: a small grid run whole and in two shards gives byte-identical result files;
//! expansion order, keys and the index are checked against the grid written here.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use report::sweep::{Grid, Index, Shard, run_points};

fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).to_path_buf()
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("sweep")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A grid in `dir` (paths relative to it, pointing into the repository's configs): a
/// quarter car over two roads at two speeds with two controllers and two sensor setups, and
/// a short stop with and without ABS on two surfaces — 2·2·2·2 + 2·2 = 20 runs.
fn write_grid(dir: &Path) -> PathBuf {
    let configs = root().join("configs");
    let c = configs.display();
    let text = format!(
        r#"
name = "test"

[controllers]
passive = {{}}
sky = {{ law = "skyhook", config = "{c}/controllers/skyhook_active.toml" }}
abs_pid = {{ config = "{c}/controllers/abs_pid_seed000.toml" }}

[sensor_faults.noisy]
seed = 3
body_imu = {{ noise_std = 0.05 }}
ride_height = {{ noise_std = 0.001 }}

[[base]]
key = "quarter"
scenario = "{c}/scenarios/seed001_quarter_bump.toml"
duration_s = 4.0
controllers = ["passive", "sky"]
roads = ["{c}/roads/seed001_bump.toml", "{c}/roads/iso8608_class_c.toml"]
speeds_mps = [10.0, 20.0]
sensor_faults = ["none", "noisy"]

[[base]]
key = "stop"
scenario = "{c}/scenarios/seed000_braking_dry_asphalt.toml"
duration_s = 6.0
controllers = ["passive", "abs_pid"]
speeds_mps = [12.0]
surfaces = ["dry_asphalt", "wet_asphalt"]
"#
    );
    let path = dir.join("grid.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Every file under `dir/runs`, name → bytes.
fn result_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn expansion_order_and_keys() {
    let dir = tmp("expansion");
    let grid = Grid::load(write_grid(&dir)).unwrap();
    assert_eq!(grid.points.len(), 20);
    let keys: Vec<&str> = grid.points.iter().map(|p| p.key.as_str()).collect();
    // Bases, then controllers, roads, speeds, surfaces, sensor setups, innermost last.
    assert_eq!(
        &keys[..5],
        [
            "quarter.passive.seed001_bump.v10.dry_asphalt.none",
            "quarter.passive.seed001_bump.v10.dry_asphalt.noisy",
            "quarter.passive.seed001_bump.v20.dry_asphalt.none",
            "quarter.passive.seed001_bump.v20.dry_asphalt.noisy",
            "quarter.passive.iso8608_class_c.v10.dry_asphalt.none",
        ]
    );
    assert_eq!(keys[8], "quarter.sky.seed001_bump.v10.dry_asphalt.none");
    assert_eq!(
        &keys[16..],
        [
            "stop.passive.flat.v12.dry_asphalt.none",
            "stop.passive.flat.v12.wet_asphalt.none",
            "stop.abs_pid.flat.v12.dry_asphalt.none",
            "stop.abs_pid.flat.v12.wet_asphalt.none",
        ]
    );
    assert!(grid.points.iter().enumerate().all(|(i, p)| p.index == i));
    // The same file expands the same way every time.
    let again = Grid::load(dir.join("grid.toml")).unwrap();
    assert_eq!(again.points, grid.points);
    // The point's scenario carries its coordinates.
    let p = &grid.points[17];
    let s = grid.scenario(p);
    assert_eq!(s.file.surface, plant::scenario::SurfaceName::WetAsphalt);
    assert_eq!(s.file.braking.unwrap().initial_speed_mps, 12.0);
    assert_eq!(s.file.duration_s, 6.0);
    let q = grid.scenario(&grid.points[1]);
    assert_eq!(q.road.speed.mps(), 10.0);
    assert_eq!(q.file.sensors.body_imu.noise_std, 0.05);
}

#[test]
fn two_shards_give_the_same_files_as_one_run() {
    let dir = tmp("shards");
    let grid = Grid::load(write_grid(&dir)).unwrap();
    let whole = dir.join("whole");
    let split = dir.join("split");
    let all = grid.shard(Shard::ALL);
    let records = run_points(&grid, &all, &whole, &|_| {}).unwrap();
    assert_eq!(records.len(), 20);
    let failed: Vec<_> = records.iter().filter(|r| r.error.is_some()).collect();
    assert!(failed.is_empty(), "{failed:#?}");
    let mut shard_indices = Vec::new();
    for i in 0..2 {
        let shard = Shard { index: i, count: 2 };
        let points = grid.shard(shard);
        assert_eq!(points.len(), 10);
        assert!(points.iter().all(|p| p.index % 2 == i));
        shard_indices.extend(points.iter().map(|p| p.index));
        // One shard at a time on one thread, the other on the default pool: order and
        // parallelism must not matter.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(i + 1)
            .build()
            .unwrap();
        let r = pool
            .install(|| run_points(&grid, &points, &split, &|_| {}))
            .unwrap();
        Index::of_records(&grid, shard, &r)
            .write(&split, shard)
            .unwrap();
    }
    shard_indices.sort_unstable();
    assert_eq!(shard_indices, (0..20).collect::<Vec<_>>());
    let a = result_files(&whole);
    let b = result_files(&split);
    assert_eq!(a.len(), 20);
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "same set of files"
    );
    for (name, bytes) in &a {
        assert!(
            b[name] == *bytes,
            "{name} differs between sharded and whole runs"
        );
    }
    assert!(split.join("index-shard-0-of-2.json").is_file());
    assert!(split.join("summary-shard-1-of-2.csv").is_file());

    // The merged index of the shards' files equals the index of the whole run's records.
    let merged = Index::of_files(&grid, &split).unwrap();
    let direct = Index::of_records(&grid, Shard::ALL, &records);
    assert_eq!(merged.to_json(), direct.to_json());
    assert!(merged.missing.is_empty());
    assert_eq!(merged.completed, 20);
    let csv = merged.to_csv();
    assert_eq!(csv.lines().count(), 21);
    assert!(
        csv.lines()
            .nth(17)
            .unwrap()
            .starts_with("16,stop.passive.flat.v12.dry_asphalt.none,")
    );

    // Physics the records must show: ABS stops shorter than locked wheels, above the floor;
    // the skyhook law moves its actuator, passive does not.
    let rec = |key: &str| {
        let v: serde_json::Value = serde_json::from_slice(&a[&format!("{key}.json")]).unwrap();
        v
    };
    let stop = |key: &str| {
        let b = &rec(key)["metrics"]["braking"];
        (
            b["stopping_distance_m"].as_f64().unwrap(),
            b["distance_floor_m"].as_f64().unwrap(),
        )
    };
    let (locked, floor) = stop("stop.passive.flat.v12.wet_asphalt.none");
    let (abs, _) = stop("stop.abs_pid.flat.v12.wet_asphalt.none");
    assert!(abs < locked && abs >= floor, "{abs} {locked} {floor}");
    let force = |key: &str| {
        rec(key)["metrics"]["corners"][0]["force_peak_n"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(
        force("quarter.passive.seed001_bump.v20.dry_asphalt.none"),
        0.0
    );
    assert!(force("quarter.sky.seed001_bump.v20.dry_asphalt.none") > 10.0);
    assert_eq!(
        rec("quarter.sky.seed001_bump.v20.dry_asphalt.noisy")["point"]["sensor_fault"],
        "noisy"
    );
}

#[test]
fn missing_runs_are_listed_and_a_failed_run_is_recorded() {
    let dir = tmp("missing");
    let grid = Grid::load(write_grid(&dir)).unwrap();
    let out = dir.join("out");
    let first = grid.shard("0/4".parse().unwrap());
    run_points(&grid, &first, &out, &|_| {}).unwrap();
    let index = Index::of_files(&grid, &out).unwrap();
    assert_eq!(index.completed, 5);
    assert_eq!(index.missing.len(), 15);
    assert_eq!(index.missing[0], grid.points[1].key);

    // A stop that cannot finish in 1 s is a failed record, not an aborted sweep.
    let text = std::fs::read_to_string(dir.join("grid.toml"))
        .unwrap()
        .replace("duration_s = 6.0", "duration_s = 1.0");
    std::fs::write(dir.join("short.toml"), text).unwrap();
    let short = Grid::load(dir.join("short.toml")).unwrap();
    let p = &short.points[16];
    let r = short.run_point(p);
    assert!(r.metrics.is_none());
    assert!(r.error.as_deref().unwrap().contains("never fell"), "{r:?}");
}

#[test]
fn bad_grids_name_the_key() {
    let dir = tmp("bad");
    let good = std::fs::read_to_string(write_grid(&dir)).unwrap();
    for (from, to, expect) in [
        (
            r#"controllers = ["passive", "sky"]"#,
            r#"controllers = ["passive", "nope"]"#,
            "no controller \"nope\"",
        ),
        (
            r#"sensor_faults = ["none", "noisy"]"#,
            r#"sensor_faults = ["none", "loud"]"#,
            "sensor_faults",
        ),
        ("speeds_mps = [12.0]", "speeds_mps = [-1.0]", "speeds_mps"),
        ("duration_s = 4.0", "duration_s = 0.0", "duration_s"),
        (
            r#"controllers = ["passive", "abs_pid"]"#,
            r#"controllers = ["passive", "abs_pid", "passive"]"#,
            "share the key",
        ),
        (
            r#"key = "stop""#,
            r#"key = "quarter""#,
            "used by another base",
        ),
        ("seed = 3", "seed = 3\nbogus = 1", "bogus"),
    ] {
        assert!(good.contains(from), "{from}");
        let path = dir.join("bad.toml");
        std::fs::write(&path, good.replacen(from, to, 1)).unwrap();
        let e = Grid::load(&path).unwrap_err().to_string();
        assert!(e.contains(expect), "{to}: {e}");
    }
    // ABS on a quarter car: the law is built on the base when the grid is loaded.
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        good.replacen(
            r#"controllers = ["passive", "sky"]"#,
            r#"controllers = ["passive", "abs_pid"]"#,
            1,
        ),
    )
    .unwrap();
    let e = Grid::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("base \"quarter\", controller \"abs_pid\""),
        "{e}"
    );
}

#[test]
fn the_command_runs_lists_and_indexes_shards() {
    let dir = tmp("cli");
    let grid = write_grid(&dir);
    let out = dir.join("out");
    let exe = env!("CARGO_BIN_EXE_chassis-sweep");
    let cmd = |args: &[&str]| {
        let o = std::process::Command::new(exe).args(args).output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let g = grid.to_str().unwrap();
    let o = out.to_str().unwrap();
    let (code, stdout, _) = cmd(&["list", g, "--shard", "1/2"]);
    assert_eq!(code, Some(0));
    let listed: Vec<&str> = stdout.lines().collect();
    assert_eq!(listed.len(), 10);
    assert_eq!(
        listed[0],
        "1\tquarter.passive.seed001_bump.v10.dry_asphalt.noisy"
    );

    let (code, _, stderr) = cmd(&["run", g, "--out", o, "--shard", "1/2", "--jobs", "1"]);
    assert_eq!(code, Some(0), "{stderr}");
    // Not a terminal: plain progress lines, then the summary.
    assert!(stderr.contains("10/10 runs done"), "{stderr}");
    assert!(stderr.contains("10 runs in"), "{stderr}");
    assert!(out.join("index-shard-1-of-2.json").is_file());
    let (code, _, stderr) = cmd(&["index", g, "--out", o]);
    assert_eq!(code, Some(1), "half the grid is missing: {stderr}");
    assert!(stderr.contains("10 of 20 runs present"), "{stderr}");

    let (code, _, _) = cmd(&["run", g, "--out", o, "--shard", "0/2"]);
    assert_eq!(code, Some(0));
    let (code, _, stderr) = cmd(&["index", g, "--out", o]);
    assert_eq!(code, Some(0), "{stderr}");
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("index.json")).unwrap()).unwrap();
    assert_eq!(index["completed"], 20);
    assert_eq!(index["missing"].as_array().unwrap().len(), 0);

    let (code, _, stderr) = cmd(&["run", g, "--out", o, "--shard", "2/2"]);
    assert_eq!(code, Some(2));
    assert!(stderr.contains("expected i/n"), "{stderr}");
}
