#!/bin/sh
# Runs every fuzz target for SECONDS (default 150) after one another, growing
# fuzz/corpus/TARGET, and prints the last libFuzzer status line of each.
# Stable toolchain: RUSTC_BOOTSTRAP=1 lets cargo-fuzz pass its -Z flags. No ASan (its
# runtime flags need a nightly std): `--sanitizer none`; the code is safe Rust, so
# what is looked for is a panic, a hang (-timeout, 10 s) or an allocation beyond
# -rss_limit_mb (2048). One process, one thread: one core (libFuzzer's -jobs=1 would
# fork a child that logs to a file).
set -e
cd "$(dirname "$0")"
SECONDS_EACH=${1:-150}
mkdir -p logs
for t in $(cargo fuzz list); do
    RUSTC_BOOTSTRAP=1 nice -n 10 cargo fuzz run --sanitizer none -O "$t" -- \
        -max_total_time="$SECONDS_EACH" -max_len=16384 \
        -print_final_stats=1 -timeout=10 -rss_limit_mb=2048 >"logs/$t.log" 2>&1 || echo "$t: FAILED (see logs/$t.log)"
    echo "$t: $(grep -E '^#[0-9]+' "logs/$t.log" | tail -1)"
done
