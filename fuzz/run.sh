#!/usr/bin/env bash
# Runs every fuzz target (or the ones named) for a bounded time each, one after the other:
#   fuzz/run.sh [seconds-per-target] [target...]     (default 60 s; targets: decode eval_json scenario config)
#   FUZZ_DEBUG_ASSERTIONS=1 fuzz/run.sh ...          (with overflow checks and debug assertions)
# Needs cargo-fuzz and a nightly toolchain (`cargo install cargo-fuzz --locked`). Seeds the
# corpora first (seeds.sh), builds every target before running any, prints each target's total
# executions (libFuzzer's final stat::number_of_executed_units), exec/s and corpus size, and
# exits non-zero if any target crashed, leaked past the RSS limit or timed out (the input is
# then in fuzz/artifacts/<target>/; README.md says how it becomes a regression test).
# Not part of .ci/run: CI has no cargo-fuzz and runs the proptest versions (fuzz/props/).
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(decode eval_json scenario config)
# Per-input limits: a unit over 30 s is a hang; 2 GiB of RSS (or one malloc of it) is a leak or an
# unbounded allocation, far over what the props' memory bounds allow.
rss_mb=${FUZZ_RSS_LIMIT_MB:-2048}
timeout_s=${FUZZ_TIMEOUT_S:-30}
logs=${FUZZ_LOGS:-$PWD/target/logs}
# FUZZ_DEBUG_ASSERTIONS=1 builds with debug assertions and overflow checks (`cargo fuzz build -a`):
# slower, but an arithmetic overflow becomes a crash instead of a wrapped value.
debug_assertions=()
[ "${FUZZ_DEBUG_ASSERTIONS:-0}" = 0 ] || debug_assertions=(-a)
# Where cargo-fuzz puts the binaries: <target dir>/<host triple>/release.
bin=${CARGO_TARGET_DIR:-$PWD/target}/$(rustc +nightly -vV | sed -n 's/^host: //p')/release
mkdir -p "$logs"

# `config` compiles services/cli/config.rs in, which needs the services' crates (candle, zenoh).
features() { if [ "$1" = config ]; then echo "--features cli"; fi; }

./seeds.sh

for t in "${targets[@]}"; do
    echo "== build $t"
    # shellcheck disable=SC2046 # features() is empty or two words.
    cargo +nightly fuzz build -O "${debug_assertions[@]}" $(features "$t") "$t"
done

failed=()
summary=()
for t in "${targets[@]}"; do
    echo "== run $t for ${secs}s"
    log="$logs/$t.log"
    rc=0
    mkdir -p "artifacts/$t"
    # The binary `cargo fuzz run` would run, run directly: no cargo (nor its build lock) while fuzzing.
    "$bin/$t" "corpus/$t" -artifact_prefix="artifacts/$t/" \
        -max_total_time="$secs" -rss_limit_mb="$rss_mb" -timeout="$timeout_s" -print_final_stats=1 \
        >"$log" 2>&1 || rc=$?
    tail -n 25 "$log"
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || echo "?")
    rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || echo "?")
    rss=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || echo "?")
    files=$(find "corpus/$t" -type f | wc -l)
    kib=$(find "corpus/$t" -type f -printf '%s\n' | awk '{ s += $1 } END { printf "%d", s / 1024 }')
    if [ "$rc" -ne 0 ]; then
        failed+=("$t")
        status="FAILED (exit $rc; see $log and artifacts/$t/)"
    else
        status=ok
    fi
    summary+=("$(printf '%-10s %-6s executions %12s  exec/s %8s  peak RSS %5s MB  corpus %6s files %7s KiB' \
        "$t" "$status" "$execs" "$rate" "$rss" "$files" "$kib")")
done

echo "== summary (${secs}s per target, $(date -u +%Y-%m-%dT%H:%MZ))"
printf '%s\n' "${summary[@]}"
if [ ${#failed[@]} -gt 0 ]; then
    echo "crashed: ${failed[*]}" >&2
    exit 1
fi
