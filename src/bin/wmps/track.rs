//! `wmps track --network STATE --stream EPOCHS` (docs/formats.md, "Tracking"; the
//! formats in `wmps::io`'s docs, "Tracking"): six-degree-of-freedom tracking of every
//! transmitter of the state from a stream of epochs, one CSV row per epoch on stdout —
//! `R_HT`, `t_HT`, their σ in the stand's terms, the status and the reference
//! receivers left out.
//!
//! The epochs are a stream ([`wmps::io::track_stream`]): read line by line, each row
//! written as soon as its epoch ends (stdout buffered, flushed at the end), in bounded
//! memory. A row that cannot be used is a `fault` row and the stream goes on; when
//! there were faults, one line on stderr says how many and why the first was. Only a
//! state refused, a stream that cannot be read or a wrong header end the command with
//! an error (one line on stderr, status 1). A closed stdout (`| head`) ends it quietly.

use crate::TrackArgs;
use wmps::io::StreamError;

/// Runs the subcommand.
pub fn run(args: &TrackArgs) -> Result<(), String> {
    let state = wmps::io::read_tracking_state_file(&args.network).map_err(|e| match e {
        wmps::io::IoError::File { .. } => e.to_string(),
        _ => format!("{}: {e}", args.network.display()),
    })?;
    let file =
        std::fs::File::open(&args.stream).map_err(|e| format!("{}: {e}", args.stream.display()))?;
    let input = std::io::BufReader::with_capacity(1 << 16, file);
    let stdout = std::io::stdout();
    let out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    match wmps::io::track_stream(&state, input, out) {
        Ok(summary) => {
            if summary.faults > 0 {
                eprintln!(
                    "wmps: warning: {} of {} output rows are faults (first: {})",
                    summary.faults,
                    summary.readings,
                    summary.first_fault.as_deref().unwrap_or("unknown")
                );
            }
            Ok(())
        }
        Err(StreamError::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(StreamError::Output(e)) => Err(format!("stdout: {e}")),
        Err(e) => Err(format!("{}: {e}", args.stream.display())),
    }
}
