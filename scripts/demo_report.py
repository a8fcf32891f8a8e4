"""Helpers of scripts/demo: a one-line live status, the passive-vs-controlled comparison, and
the check that a candump capture decodes completely with cantools and chassis.dbc.

    demo_report.py status < chassisd-status.json
    demo_report.py compare PASSIVE/metrics.json CONTROLLED/metrics.json
    demo_report.py capture chassis.dbc candump.log
"""
import json
import sys


def status() -> int:
    doc = json.load(sys.stdin)
    invalid = [i["name"] for i in doc.get("inputs", []) if not i.get("valid")]
    f = doc.get("force_n", [0, 0, 0, 0])
    print(
        f"  [chassisd] mode {doc['mode']:<9} law {doc['law']:<8} tick {doc['ticks']:>6} "
        f"sync {doc['sync_step']:>6} overruns {doc['overruns']} "
        f"faults {','.join(doc['faults']) or 'none'} "
        f"invalid {','.join(invalid) or 'none'} "
        f"forces {f[0]:.0f}/{f[1]:.0f}/{f[2]:.0f}/{f[3]:.0f} N",
        flush=True,
    )
    return 0


def compare(passive_path: str, controlled_path: str) -> int:
    p = json.load(open(passive_path))
    c = json.load(open(controlled_path))
    rows = [
        ("peak body acceleration", "m/s²", p["ride"]["peak_accel_mps2"], c["ride"]["peak_accel_mps2"]),
        ("RMS body acceleration", "m/s²", p["ride"]["rms_accel_mps2"], c["ride"]["rms_accel_mps2"]),
        ("Wk-weighted RMS (ISO 2631-1)", "m/s²", p["ride"]["weighted_rms_mps2"], c["ride"]["weighted_rms_mps2"]),
        ("VDV", "m/s^1.75", p["ride"]["vdv_mps175"], c["ride"]["vdv_mps175"]),
        ("peak suspension travel", "m", max(x["travel_peak_m"] for x in p["corners"]), max(x["travel_peak_m"] for x in c["corners"])),
        ("RMS suspension travel (worst corner)", "m", max(x["travel_rms_m"] for x in p["corners"]), max(x["travel_rms_m"] for x in c["corners"])),
        ("tire-load ratio (worst corner)", "", max(x["tire_load_ratio"] for x in p["corners"]), max(x["tire_load_ratio"] for x in c["corners"])),
        ("peak actuator force", "N", max(x["force_peak_n"] for x in p["corners"]), max(x["force_peak_n"] for x in c["corners"])),
    ]
    pb, cb = p.get("braking"), c.get("braking")
    if pb and cb:
        rows += [
            ("stopping distance", "m", pb["stopping_distance_m"], cb["stopping_distance_m"]),
            ("stopping time", "s", pb["stopping_time_s"], cb["stopping_time_s"]),
            ("wheel locked (longest, any wheel)", "s", max(pb["lock_time_s"]), max(cb["lock_time_s"])),
        ]
    print(f"{c['scenario']}")
    print(f"{'':40} {'passive':>12} {c['controller']:>12} {'change':>8}")
    for name, unit, a, b in rows:
        change = f"{100.0 * (b - a) / a:+.1f} %" if a else "-"
        label = f"{name} ({unit})" if unit else name
        print(f"{label:40} {a:12.4g} {b:12.4g} {change:>8}")
    if pb and cb:
        print(f"{'floor v²/(2·μ·g) at brake onset (m)':40} {pb['distance_floor_m']:12.4g} {cb['distance_floor_m']:12.4g}")
    print(f"comfort band: passive {p['ride']['comfort']}, {c['controller']} {c['ride']['comfort']}")
    return 0


def capture(dbc_path: str, log_path: str) -> int:
    import cantools

    db = cantools.database.load_file(dbc_path, strict=True)
    frames = failed = 0
    for line in open(log_path):
        parts = line.split()
        if len(parts) < 3 or "#" not in parts[2]:
            continue
        ident, data = parts[2].split("#", 1)
        frames += 1
        try:
            db.decode_message(int(ident, 16), bytes.fromhex(data), decode_choices=True)
        except Exception as e:  # noqa: BLE001 - every failure is reported
            failed += 1
            if failed <= 5:
                print(f"cantools cannot decode {parts[2]}: {e}")
    print(f"cantools: {frames - failed} of {frames} frames decoded with {dbc_path}")
    return 1 if failed or frames == 0 else 0


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "status":
        sys.exit(status())
    if cmd == "compare" and len(sys.argv) == 4:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    if cmd == "capture" and len(sys.argv) == 4:
        sys.exit(capture(sys.argv[2], sys.argv[3]))
    print(__doc__, file=sys.stderr)
    sys.exit(2)
