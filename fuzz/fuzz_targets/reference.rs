#![no_main]
//! Fuzz target: `wmps::io::read_reference` and `read_reference_for` (both sensors) on arbitrary bytes (as lossy UTF-8). Never a panic; an error is
//! one non-empty line.

use libfuzzer_sys::fuzz_target;
use wmps_fuzz::{check_message, text};

fuzz_target!(|data: &[u8]| {
    let text = text(data);
    if let Err(e) = wmps::io::read_reference(&text) {
        check_message(&e);
    }
    if let Err(e) = wmps::io::read_reference_for(&text, &wmps::sensors::Accelerometer::default()) {
        check_message(&e);
    }
});
