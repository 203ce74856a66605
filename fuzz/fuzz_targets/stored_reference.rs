#![no_main]
//! Fuzz target: `ReferenceState::from_json_of` (both sensors) on arbitrary bytes (as lossy UTF-8). Never a panic; an error is
//! one non-empty line.

use libfuzzer_sys::fuzz_target;
use wmps_fuzz::{check_message, text};

fuzz_target!(|data: &[u8]| {
    let text = text(data);
    use wmps::compensation::ReferenceState;
    use wmps::sensors::{AccelerometerReading, TiltReading};
    if let Err(e) = ReferenceState::<TiltReading>::from_json_of(&text) {
        check_message(&e);
    }
    if let Err(e) = ReferenceState::<AccelerometerReading>::from_json_of(&text) {
        check_message(&e);
    }
});
