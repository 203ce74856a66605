//! `wmps orient NETWORK [--datum control|free|transmitter:ID] [--out FILE] [--timing]`: the bundle
//! adjustment of a network (docs/formats.md; the format in `wmps::io`'s docs, "Network
//! files"); the JSON of poses, σ, the model test and the rejected scan angles on stdout
//! or, with `--out`, to FILE (written completely or not at all).
//!
//! Exit status: 0 when the model test passed (after any gross errors were found, named
//! and removed); 3 when the JSON is written but the model test still fails, with one
//! line on stderr; 1 when the input is refused (one line on stderr, nothing written).

use crate::OrientArgs;
use wmps::io::{
    parse_datum, read_network_file, write_network_solution, write_network_solution_file,
};
use wmps::orient::{orient, OrientOptions};

/// Runs the subcommand: `Ok(None)` when the model test passed, `Ok(Some(line))` when
/// the JSON was written but the test failed.
pub fn run(args: &OrientArgs) -> Result<Option<String>, String> {
    let datum = args
        .datum
        .as_deref()
        .map(parse_datum)
        .transpose()
        .map_err(|e| e.to_string())?;
    let name = args.network.display().to_string();
    if let Some(out) = &args.out {
        wmps::io::check_distinct(&[("NETWORK", &args.network), ("--out", out)])
            .map_err(|e| e.to_string())?;
    }
    let problem = read_network_file(&args.network, datum).map_err(|e| match e {
        wmps::io::IoError::File { .. } => e.to_string(),
        _ => format!("{name}: {e}"),
    })?;
    let solution =
        orient(&problem, &OrientOptions::default()).map_err(|e| format!("{name}: {e}"))?;
    if args.timing {
        // The process CPU clock ticks at 10 ms: the same orientation repeated until
        // 0.5 s of CPU (at most 1000 runs), the time per run.
        let (cpu0, wall0) = (cpu_seconds(), std::time::Instant::now());
        let mut runs = 0u32;
        let enough = || {
            let spent = cpu_seconds() - cpu0;
            // Without a CPU clock, by the wall clock.
            if spent.is_nan() {
                wall0.elapsed().as_secs_f64() >= 0.5
            } else {
                spent >= 0.5
            }
        };
        while runs < 1000 && (runs == 0 || !enough()) {
            let again =
                orient(&problem, &OrientOptions::default()).map_err(|e| format!("{name}: {e}"))?;
            std::hint::black_box(again);
            runs += 1;
        }
        eprintln!(
            "wmps orient: timing: cpu_s={:.6} wall_s={:.6} runs={runs}",
            (cpu_seconds() - cpu0) / f64::from(runs),
            wall0.elapsed().as_secs_f64() / f64::from(runs)
        );
    }
    match &args.out {
        Some(out) => write_network_solution_file(out, &solution).map_err(|e| e.to_string())?,
        None => outln!("{}", write_network_solution(&solution)),
    }
    if !solution.fit.passed {
        let kept: Vec<String> = solution
            .kept_suspects
            .iter()
            .map(|k| format!("{} kept ({})", k.kind, k.reason))
            .collect();
        return Ok(Some(format!(
            "{name}: the network fails its model test ({}); {} observation(s) rejected{}{}",
            solution.fit,
            solution.rejected.len(),
            if kept.is_empty() { "" } else { "; " },
            kept.join("; ")
        )));
    }
    if !solution.termination.converged() {
        return Ok(Some(format!(
            "{name}: the adjustment did not converge ({})",
            solution.termination
        )));
    }
    Ok(None)
}

/// utime + stime of this process, all threads (s; Linux `/proc/self/stat`, 10 ms
/// ticks; NaN elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    let Some(rest) = s.rsplit(')').next() else {
        return f64::NAN;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    // Fields 14 and 15 of stat (1-based), i.e. 11 and 12 after the ')'.
    (ticks(11) + ticks(12)) / 100.0
}
