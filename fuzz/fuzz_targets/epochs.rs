#![no_main]
//! Fuzz target: the epochs stream of `wmps track` (`wmps::io::track_stream`) on
//! arbitrary bytes (the stream reads bytes itself), with a fixed state
//! (`epochs_state.json`: two inclinometer transmitters of two fans, one accelerometer
//! transmitter, four reference receivers). Never a panic; one output row per epoch or
//! bad row (`summary.readings`); a bad row never ends the stream: a valid row appended
//! after the fuzzer's bytes is always the last output row (tracked, or a `fault` row
//! of its time and transmitter); memory bounded on a long line (`-rss_limit_mb`).

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;
use wmps::io::TrackingState;
use wmps_fuzz::check_message;

/// The row appended after the fuzzer's bytes: a time later than any the fuzzer can
/// write that is finite (almost), one transmitter, one reference.
const LAST: &str = "1e300,T2,sweep,R4,0.5,1.5,";

fn state() -> &'static TrackingState {
    static STATE: OnceLock<TrackingState> = OnceLock::new();
    STATE.get_or_init(|| {
        wmps::io::read_tracking_state(include_str!("epochs_state.json")).expect("the state")
    })
}

fuzz_target!(|data: &[u8]| {
    let state = state();
    let mut input = data.to_vec();
    input.push(b'\n');
    input.extend_from_slice(LAST.as_bytes());
    input.push(b'\n');
    let mut out = Vec::new();
    match wmps::io::track_stream(state, &input[..], &mut out) {
        Ok(s) => {
            assert!(s.faults <= s.readings);
            let text = String::from_utf8(out).expect("the output is UTF-8");
            let rows: Vec<&str> = text.lines().collect();
            assert_eq!(rows[0], wmps::io::TRACKED_HEADER);
            assert_eq!(
                rows.len() as u64,
                s.readings + 1,
                "one output row per epoch or bad row"
            );
            assert_eq!(
                text.matches('\n').count(),
                rows.len(),
                "rows end in a line break"
            );
            for r in &rows[1..] {
                assert_eq!(r.split(',').count(), 22, "22 fields: {r:?}");
            }
            // The stream went on to its end: the appended row is the last (or part of
            // the last epoch, one of time 1e300 and transmitter T2).
            let last: Vec<&str> = rows.last().unwrap().split(',').collect();
            assert_eq!(last[1], "T2", "the stream ended early: {:?}", rows.last());
            assert_eq!(
                last[0].parse::<f64>().ok(),
                Some(1e300),
                "the stream ended early: {:?}",
                rows.last()
            );
            if s.faults > 0 {
                let f = s.first_fault.as_deref().expect("a first fault");
                assert!(
                    f.starts_with("epochs line ") && !f.contains(['\n', '\r']),
                    "{f:?}"
                );
            }
        }
        Err(e) => check_message(&e),
    }
});
