//! The best suspension controller on an ISO 8608 class C road at 20 m/s (seed 001's quarter
//! car): the LQR with a travel weight lowers the Wk-weighted RMS body acceleration by at
//! least 30 % against the passive car, with no more RMS suspension travel and the dynamic
//! tire load below the static load throughout.

use std::path::PathBuf;

use plant::scenario::{Scenario, run};
use report::suspension::build_law;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn lqr_on_iso_class_c_beats_passive_comfort_within_travel_and_tire_load() {
    let s = Scenario::load(root().join("configs/scenarios/seed001_quarter_iso_c.toml")).unwrap();
    let mut passive = build_law("passive", None, &s).unwrap();
    let p = run(&s, passive.as_mut()).unwrap().metrics;
    let cfg = root().join("configs/controllers/lqr_seed001_quarter_iso_c.toml");
    let mut lqr = build_law("lqr", Some(&cfg), &s).unwrap();
    let a = run(&s, lqr.as_mut()).unwrap().metrics;
    let (pc, ac) = (&p.corners[0], &a.corners[0]);
    let reduction = 1.0 - a.ride.weighted_rms_mps2 / p.ride.weighted_rms_mps2;
    println!(
        "ISO 8608 C, 20 m/s, seed 001 quarter car: Wk-weighted RMS {:.4} m/s² (passive {:.4}, -{:.1} %), \
         RMS travel {:.5} m (passive {:.5}), tire-load ratio {:.3} (passive {:.3}), peak force {:.0} N",
        a.ride.weighted_rms_mps2,
        p.ride.weighted_rms_mps2,
        100.0 * reduction,
        ac.travel_rms_m,
        pc.travel_rms_m,
        ac.tire_load_ratio,
        pc.tire_load_ratio,
        ac.force_peak_n
    );
    assert!(reduction >= 0.30, "weighted RMS reduction {reduction:.3}");
    assert!(ac.travel_rms_m <= pc.travel_rms_m);
    assert!(ac.tire_load_ratio < 1.0);
    let c = a.constraints.expect("seed 001's car has limits");
    assert!(c.travel_ok && c.force_ok && c.tire_load_ok, "{c:?}");
}
