//! Shared helpers of the fuzz targets: the input as text, the property every reader's
//! error must have, and a monitor to feed the readings stream.

use wmps::compensation::{
    Compensator, CompensatorOptions, Monitor, MonitorSettings, ReferenceState,
};
use wmps::frames::{Rotation, H, I, T};
use wmps::sensors::TiltSensorModel;

/// The fuzzer's bytes as text: invalid UTF-8 replaced (the readers take `&str`).
pub fn text(data: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(data)
}

/// A reader's error message must be one line that says something.
pub fn check_message(e: &dyn std::fmt::Display) {
    let m = e.to_string();
    assert!(!m.trim().is_empty(), "empty error message");
    assert!(
        !m.contains(['\n', '\r']),
        "error message of more than one line: {m:?}"
    );
}

/// Feeds `data` to [`wmps::io::compensate_stream`] with a monitor of `sensor` (a
/// reference of a known attitude), checking the summary is consistent with the input.
pub fn readings<S: TiltSensorModel + Clone>(sensor: S, data: &[u8]) {
    let r_ti: Rotation<T, I> = Rotation::from_euler_zyx(0.002, -0.001, 1.2);
    let r_ht: Rotation<H, T> = Rotation::rz(0.4);
    let reading = sensor.predict(&(r_ti * r_ht)).expect("reference reading");
    let reference = ReferenceState {
        rotation: r_ht,
        reading,
        translation: None,
    };
    let options = CompensatorOptions::with_sensor(sensor);
    let c = Compensator::with_sensor(r_ti, None, reference, options).expect("compensator");
    let mut m = Monitor::new(c, MonitorSettings::default()).expect("monitor");
    let mut out = Vec::new();
    match wmps::io::compensate_stream(&mut m, data, &mut out) {
        Ok(s) => {
            assert!(s.faults <= s.readings);
            let rows = out.iter().filter(|&&b| b == b'\n').count() as u64;
            assert_eq!(rows, s.readings + 1, "one output row per reading");
            if let Some(f) = &s.first_fault {
                assert!(
                    !f.contains(['\n', '\r']),
                    "fault of more than one line: {f:?}"
                );
            }
        }
        Err(e) => check_message(&e),
    }
}
