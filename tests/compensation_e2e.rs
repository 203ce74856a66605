//! End to end (issue 5): four transmitters, one stand tilts by 30″; receivers located
//! with the old orientation, the compensated one and the truth. The scenario is the
//! example's (`examples/compensation.rs`), so what it prints is what is checked here.
//!
//! Receiver positioning is a local least-squares intersection of planes standing in for
//! `wmps::positioning` (see `locate` in the example: one function to swap).

#[path = "../examples/compensation.rs"]
mod scenario;

use wmps::compensation::Status;
use wmps::sensors::ARCSEC;

#[test]
fn compensated_error_is_near_the_noise_and_the_old_one_is_not() {
    for seed in [2017, 1, 2, 3] {
        let r = scenario::run_scenario(seed).unwrap();
        for (k, s) in r.status.iter().enumerate() {
            let want = if k == scenario::MOVED {
                Status::Compensated
            } else {
                Status::Stable
            };
            assert_eq!(*s, want, "seed {seed}, T{}", k + 1);
        }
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
        eprintln!(
            "seed {seed}: rms old {:.1} µm, compensated {:.1} µm, truth {:.1} µm",
            r.rms_old * 1e6,
            r.rms_compensated * 1e6,
            r.rms_truth * 1e6
        );
        assert!(r.rms_old > 4.0 * r.rms_truth, "seed {seed}: {r:?}");
        // The compensated orientation adds the filtered reading's ≈ 0.5″ (and R_TI's
        // ≈ 0.6″) of tilt error: ≈ 0.8″ × 7 m ≈ 27 µm at most on one transmitter's
        // planes, beside ≈ 40 µm of scan noise — 1.5 × the truth's error bounds it.
        assert!(r.rms_compensated < 1.5 * r.rms_truth, "seed {seed}: {r:?}");
        assert!(r.rms_old > 3.0 * r.rms_compensated, "seed {seed}: {r:?}");
    }
}
