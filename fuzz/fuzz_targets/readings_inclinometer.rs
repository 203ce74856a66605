#![no_main]
//! Fuzz target: the readings stream of `wmps compensate`
//! (`wmps::io::compensate_stream`) with the inclinometer, on arbitrary bytes (the stream
//! reads bytes itself). Never a panic; one output row per reading.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    wmps_fuzz::readings(wmps::sensors::Inclinometer::default(), data);
});
