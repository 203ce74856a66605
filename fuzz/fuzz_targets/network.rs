#![no_main]
//! Fuzz target: `wmps::io::read_network(&text, None)` on arbitrary bytes (as lossy UTF-8). Never a panic; an
//! error is one non-empty line.

use libfuzzer_sys::fuzz_target;
use wmps_fuzz::{check_message, text};

fuzz_target!(|data: &[u8]| {
    let text = text(data);
    if let Err(e) = wmps::io::read_network(&text, None) {
        check_message(&e);
    }
});
