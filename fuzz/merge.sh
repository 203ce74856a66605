#!/bin/sh
# Minimises what the runs grew (WORK/TARGET, default /tmp/wmps-fuzz) into corpus/TARGET:
# the hand-written seeds (names not 40 hex digits) kept as they are, then the inputs of
# at most 2 kB (the old ones and the grown ones) merged by libFuzzer's set cover
# (`-merge=1 -set_cover_merge=1`) over what the hand-written seeds already cover, at
# most KEEP (default 40) of them kept (the smallest).
set -eu
cd "$(dirname "$0")"
WORK=${WORK:-/tmp/wmps-fuzz}
KEEP=${KEEP:-40}
BIN=target/x86_64-unknown-linux-gnu/release
for t in "$@"; do
    m=$(mktemp -d)
    mkdir "$m/out" "$m/in"
    ls "corpus/$t" | grep -Ev '^[0-9a-f]{40}$' | while read -r f; do cp "corpus/$t/$f" "$m/out/"; done
    for d in "corpus/$t" "$WORK/$t"; do
        find "$d" -maxdepth 1 -type f -size -2049c | while read -r f; do
            b=$(basename "$f")
            if echo "$b" | grep -Eq '^[0-9a-f]{40}$'; then cp "$f" "$m/in/$b"; fi
        done
    done
    nice -n 15 "$BIN/$t" -merge=1 -set_cover_merge=1 -max_len=16384 -timeout=10 \
        -rss_limit_mb=2048 "$m/out" "$m/in" >"logs/$t.merge.log" 2>&1
    new=$(ls "$m/out" | grep -E '^[0-9a-f]{40}$' | wc -l)
    echo "$t: $(ls "$m/in" | wc -l) inputs, the set cover keeps $new"
    rm -f "corpus/$t"/*
    ls "$m/out" | grep -Ev '^[0-9a-f]{40}$' | while read -r f; do cp "$m/out/$f" "corpus/$t/"; done
    ls -Sr "$m/out" | grep -E '^[0-9a-f]{40}$' | head -n "$KEEP" | while read -r f; do cp "$m/out/$f" "corpus/$t/"; done
    rm -rf "$m"
done
du -sh corpus; du -sh --apparent-size corpus
