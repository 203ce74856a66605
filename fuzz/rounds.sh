#!/bin/sh
# Runs the fuzz targets to a plateau, one at a time on one core: each target in rounds
# of ROUND seconds (default 240) or, with RUNS set, of RUNS executions (ROUND then only
# caps a round's time) on a copy of its corpus (WORK/TARGET, default /tmp/wmps-fuzz),
# until a whole round raised neither `cov` nor `ft` (PLATEAU=ft, the default) or no
# `cov` (PLATEAU=cov: no new edge), or the time is past STOP (a `date +%s`, default:
# none). NICE (default 15) is the fuzzer's niceness. The order is the arguments' (default: every
# target); a target still rising goes to the back of the queue. Logs:
# logs/TARGET.N.log; one summary line per round in logs/rounds.txt.
set -eu
cd "$(dirname "$0")"
ROUND=${ROUND:-240}
WORK=${WORK:-/tmp/wmps-fuzz}
STOP=${STOP:-9999999999}
PLATEAU=${PLATEAU:-ft}
NICE=${NICE:-15}
BIN=target/x86_64-unknown-linux-gnu/release
mkdir -p logs artifacts "$WORK"
queue=${*:-$(cargo fuzz list)}
for t in $queue; do
    [ -d "$WORK/$t" ] || cp -r "corpus/$t" "$WORK/$t"
done
while [ -n "$queue" ]; do
    set -- $queue
    t=$1
    shift
    queue=$*
    now=$(date +%s)
    [ "$now" -lt "$STOP" ] || { echo "STOP: left $t $queue" >>logs/rounds.txt; break; }
    left=$((STOP - now))
    secs=$ROUND
    [ "$left" -lt "$secs" ] && secs=$left
    n=1
    while [ -e "logs/$t.$n.log" ]; do n=$((n + 1)); done
    log="logs/$t.$n.log"
    nice -n "$NICE" "$BIN/$t" ${RUNS:+-runs=$RUNS} -max_total_time="$secs" -max_len=16384 -timeout=10 \
        -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="artifacts/$t-" "$WORK/$t" >"$log" 2>&1 || echo "$t: FAILED (see $log)" >>logs/rounds.txt
    # The round's start (INITED) and its last line raising cov or ft.
    summary=$(awk '
        /INITED/ { for (i = 1; i <= NF; i++) { if ($i == "cov:") c0 = $(i+1); if ($i == "ft:") f0 = $(i+1) }; c = c0; f = f0; last = 0; lastcov = 0 }
        /^#[0-9]+/ && !/INITED/ { for (i = 1; i <= NF; i++) { if ($i == "cov:") cc = $(i+1); if ($i == "ft:") ff = $(i+1) }
                    if (cc > c || ff > f) { last = substr($1, 2) }; if (cc > c) { lastcov = substr($1, 2); c = cc }; if (ff > f) f = ff }
        /stat::number_of_executed_units/ { execs = $2 }
        /stat::average_exec_per_sec/ { rate = $2 }
        END { printf "inited cov %s ft %s; final cov %s ft %s; execs %s (%s/s); last new cov at %s; last new at %s", c0, f0, c, f, execs, rate, lastcov, last }' "$log")
    echo "$t round $n ($secs s): $summary" >>logs/rounds.txt
    case "$PLATEAU:$summary" in
        ft:*"last new at 0" | cov:*"last new cov at 0;"*) echo "$t: plateau" >>logs/rounds.txt ;;
        *) queue="$queue $t" ;;
    esac
done
