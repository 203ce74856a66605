//! End to end (issues 5 and 10): four transmitters with tilt sensors, one stand tilts;
//! receivers located with the old orientation, the compensated one and the truth —
//! for fan-plane transmitters with inclinometers and for Lighthouse v2 base stations
//! with accelerometers. The scenarios are the example's (`examples/compensation.rs`),
//! so what it prints is what is checked here.

#[path = "../examples/compensation.rs"]
mod scenario;

use scenario::{ScenarioResult, MOVED};
use wmps::compensation::Status;
use wmps::sensors::ARCSEC;

fn check_statuses(name: &str, seed: u64, r: &ScenarioResult) {
    for (k, s) in r.status.iter().enumerate() {
        let want = if k == MOVED {
            Status::Compensated
        } else {
            Status::Stable
        };
        assert_eq!(*s, want, "{name} seed {seed}, {}", r.ids[k]);
    }
}

fn show(name: &str, seed: u64, r: &ScenarioResult) {
    eprintln!(
        "{name} seed {seed}: threshold {:.1}″, tilt seen {:.2}″, up error {:.2}″, rotation error {:.2}″, rms old {:.1} µm, compensated {:.1} µm, truth {:.1} µm",
        r.stable_threshold / ARCSEC,
        r.tilt_change / ARCSEC,
        r.up_error / ARCSEC,
        r.rotation_error / ARCSEC,
        r.rms_old * 1e6,
        r.rms_compensated * 1e6,
        r.rms_truth * 1e6
    );
}

#[test]
fn compensated_error_is_near_the_noise_and_the_old_one_is_not() {
    for seed in [2017, 1, 2, 3] {
        let r = scenario::run_scenario(seed).unwrap();
        show("fan plane", seed, &r);
        check_statuses("fan plane", seed, &r);
        assert!(
            (r.tilt_change / ARCSEC - 30.0).abs() < 3.0,
            "seed {seed}: {}″",
            r.tilt_change / ARCSEC
        );
        // The filtered reading (median 5, τ = 1 s) leaves ≈ 0.5″ of noise per axis.
        assert!(
            r.up_error < 2.5 * ARCSEC,
            "seed {seed}: {}″",
            r.up_error / ARCSEC
        );
        assert!(r.rms_old > 4.0 * r.rms_truth, "seed {seed}: {r:?}");
        // The compensated orientation adds the filtered reading's ≈ 0.5″ (and R_TI's
        // ≈ 0.6″) of tilt error: ≈ 0.8″ × 7 m ≈ 27 µm at most on one transmitter's
        // planes, beside ≈ 40 µm of scan noise — 1.5 × the truth's error bounds it.
        assert!(r.rms_compensated < 1.5 * r.rms_truth, "seed {seed}: {r:?}");
        assert!(r.rms_old > 3.0 * r.rms_compensated, "seed {seed}: {r:?}");
    }
}

#[test]
fn lighthouse_stations_with_accelerometers_compensate_a_bumped_mount() {
    for seed in [2017, 1, 2, 3, 4, 5] {
        let r = scenario::run_lighthouse(seed).unwrap();
        show("lighthouse", seed, &r);
        check_statuses("lighthouse", seed, &r);
        // The accelerometer's 1e-4 g is ≈ 21″ of tilt per reading: the derived stable
        // threshold (Rayleigh, p_fa = 1e-3) is 21″ × √(2 ln 1000) ≈ 77″, above a 30″
        // tilt (hence the 5′ bump) and below 300″.
        let threshold = r.stable_threshold / ARCSEC;
        assert!(
            (70.0..85.0).contains(&threshold),
            "seed {seed}: {threshold}″"
        );
        // The filter (median 5, τ = 30 s at 10 Hz) leaves 21″ × √(π/10 · 5 · g/(2 − g)),
        // g = 0.1/30, ≈ 1.05″ per axis (the 5 bounds the median's correlation).
        assert!(
            (r.tilt_change / ARCSEC - 300.0).abs() < 5.0,
            "seed {seed}: {}″",
            r.tilt_change / ARCSEC
        );
        // A Rayleigh error with scale ≈ 1.05″ exceeds 4.5″ with probability ≈ 1e-4.
        assert!(
            r.up_error < 4.5 * ARCSEC,
            "seed {seed}: {}″",
            r.up_error / ARCSEC
        );
        // No twist is the hinge's motion: the heading adds only R_TI's 30″ yaw error
        // times the tilt (≈ 0.04″).
        assert!(
            r.rotation_error - r.up_error < 0.1 * ARCSEC,
            "seed {seed}: {r:?}"
        );
        // 300″ at 2–6 m moves the old planes by 3–9 mm: the old orientation is far off.
        assert!(r.rms_old > 50.0 * r.rms_truth, "seed {seed}: {r:?}");
        assert!(r.rms_old > 20.0 * r.rms_compensated, "seed {seed}: {r:?}");
        // The compensated orientation adds ≲ 4.5″ × ≈ 4 m ≈ 18 µm on two of the eight
        // planes beside ≈ 15 µm of scan noise (0.87″ at ≈ 4 m) on each: at most twice
        // the truth's error.
        assert!(r.rms_compensated < 2.0 * r.rms_truth, "seed {seed}: {r:?}");
    }
}
