//! `wmps montecarlo --trials M [--postures 4..14] [--backend B|all] --out DIR`
//! (docs/formats.md): the Monte Carlo study of the calibration (paper section 5, figure 4).
//! Writes `DIR/montecarlo.csv` and the plots `DIR/montecarlo.png`, `DIR/montecarlo.svg`.
use crate::MontecarloArgs;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::str::FromStr;
use wmps::calibration::Backend;
use wmps::sim::montecarlo::{run as run_mc, MonteCarloConfig};
use wmps::sim::plot::plot_montecarlo;

/// Parses `A..B` (inclusive) or a single `N`.
fn parse_postures(s: &str) -> Result<Vec<usize>, String> {
    let bad = |why: &str| format!("--postures \"{s}\": {why} (expected A..B, e.g. 4..14, or N)");
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| bad(&format!("\"{}\" is not a whole number", t.trim())))
    };
    let (a, b) = match s.split_once("..") {
        Some((a, b)) => (num(a)?, num(b.trim_start_matches('='))?),
        None => {
            let n = num(s)?;
            (n, n)
        }
    };
    if a > b {
        return Err(bad("the range is empty"));
    }
    if a < 3 {
        return Err(bad("at least 3 postures are needed"));
    }
    if b > 1000 {
        return Err(bad("at most 1000 postures"));
    }
    Ok((a..=b).collect())
}

fn parse_backends(s: &str) -> Result<Vec<Backend>, String> {
    if s == "all" {
        return Ok(Backend::ALL.to_vec());
    }
    s.split(',')
        .map(|b| Backend::from_str(b.trim()).map_err(|e| format!("--backend: {e}, or all")))
        .collect()
}

/// Runs the subcommand.
pub fn run(args: &MontecarloArgs) -> Result<(), String> {
    let postures = parse_postures(&args.postures)?;
    let backends = parse_backends(&args.backend)?;
    if args.trials < 2 {
        return Err(format!(
            "--trials {}: at least 2 are needed for a spread",
            args.trials
        ));
    }
    const MAX_TRIALS: usize = 100_000_000;
    if args.trials > MAX_TRIALS {
        return Err(format!("--trials {}: at most {MAX_TRIALS}", args.trials));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| {
        format!(
            "--out {}: cannot create the folder: {e}",
            args.out.display()
        )
    })?;
    let config = MonteCarloConfig {
        postures,
        backends,
        trials: args.trials,
        seed: args.seed,
        ..MonteCarloConfig::default()
    };
    config.validate().map_err(|e| e.to_string())?;
    let total = config
        .postures
        .len()
        .saturating_mul(config.mechanical.len())
        .saturating_mul(config.trials);
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template(
            "{spinner} montecarlo [{elapsed_precise}] {wide_bar} {pos}/{len} trials (eta {eta})",
        ) {
            b.set_style(style);
        }
        b
    };
    let progress = |done: usize, _total: usize| {
        if done % 64 == 0 || done == total {
            bar.set_position(done as u64);
        }
    };
    let table = run_mc(&config, &progress).map_err(|e| format!("montecarlo: {e}"))?;
    bar.finish_and_clear();
    let csv_path = args.out.join("montecarlo.csv");
    wmps::io::write_file_atomic(&csv_path, table.to_csv().as_bytes()).map_err(|e| match e {
        wmps::io::IoError::File { path, reason } => format!("{path}: cannot write: {reason}"),
        other => other.to_string(),
    })?;
    let plots = plot_montecarlo(&table, &args.out.join("montecarlo")).map_err(|e| e.to_string())?;
    for r in table.rows.iter().filter(|r| r.failures > 0) {
        eprintln!(
            "wmps: warning: N = {}, mechanical = {}, {}: {} of {} trials failed (first: {})",
            r.postures,
            r.mechanical,
            r.backend,
            r.failures,
            r.failures + r.trials,
            r.first_failure
                .as_ref()
                .map_or_else(|| "?".to_string(), ToString::to_string)
        );
    }
    outln!("{}", csv_path.display());
    for p in plots {
        outln!("{}", p.display());
    }
    // Every backend of the run, built-in or not, as the rows label them.
    for b in config.trial_backends() {
        if let Some(f) = table.findings(b.id()) {
            outln!("{}: {f}", b.id());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn postures_ranges() {
        assert_eq!(parse_postures("4..14").unwrap().len(), 11);
        assert_eq!(parse_postures("6").unwrap(), vec![6]);
        assert_eq!(parse_postures("4..=5").unwrap(), vec![4, 5]);
        assert!(parse_postures("14..4").is_err());
        assert!(parse_postures("2..4").is_err());
        assert!(parse_postures("a..4").is_err());
        assert!(parse_postures("").is_err());
        assert!(parse_backends("nope").is_err());
        assert_eq!(parse_backends("all").unwrap().len(), 4);
    }
}
