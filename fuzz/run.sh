#!/usr/bin/env bash
# Builds the fuzz targets and runs each for SECONDS (default 30), FUZZ_JOBS at a time (default 2, the CI
# machine's cores), each
# on a fresh copy of its seed corpus (seeds/TARGET, made by `cargo run -p codedcam-cli --example fuzz_seeds --
# fuzz/seeds`) and its regressions (regressions/TARGET). Fails, listing the inputs, when any target crashes,
# aborts, runs out of memory (libFuzzer's -rss_limit_mb=2048; the readers' own budget is 1 GiB) or takes more
# than 30 s on one input (a loaded machine makes a wall-clock limit noisy); the inputs are kept in fuzz/artifacts/TARGET/.
#
#   fuzz/run.sh [SECONDS] [TARGET...]
#
# FUZZ_FORK=N runs each target in N libFuzzer worker processes (-fork=N) sharing one corpus, for long runs on
# several cores (the CPU seconds then count every worker).
#
# Each target's libFuzzer log is kept in artifacts/TARGET/run.log, and its summary line gives the executions,
# the coverage, the wall seconds and the CPU seconds the target had (on a shared machine the two differ).
#
# Needs nightly Rust (`rustup toolchain list`); it builds with cargo-fuzz's flags (coverage instrumentation,
# no sanitizer: the readers are safe Rust; debug assertions and overflow checks on), without cargo-fuzz
# itself. With cargo-fuzz installed, `cargo +nightly fuzz run -O -a -s none TARGET` does the same.
set -euo pipefail
cd "$(dirname "$0")"
secs="${1:-30}"
shift || true
all=(npy mat png_folder gif tiff study_config checkpoint pattern_manifest calibration)
targets=("${@:-${all[@]}}")
[ "${#targets[@]}" -gt 0 ] || targets=("${all[@]}")
triple="$(rustc +nightly -vV | sed -n 's/^host: //p')"
RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cllvm-args=-simplifycfg-branch-fold-threshold=0 \
-Cllvm-args=-sanitizer-coverage-stack-depth -Cdebug-assertions -Coverflow-checks" \
  cargo +nightly build -q --release --target "$triple" --bins
bin="target/$triple/release"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
run_one() {
  local t="$1"
  mkdir -p "$work/corpus/$t" "artifacts/$t"
  cp seeds/"$t"/* "$work/corpus/$t/"
  [ -d "regressions/$t" ] && cp regressions/"$t"/* "$work/corpus/$t/"
  local start=$SECONDS status=0
  local timer=()
  [ -x /usr/bin/time ] && timer=(/usr/bin/time -o "$work/$t.cpu" -f '%U %S')
  local fork=()
  [ "${FUZZ_FORK:-1}" -gt 1 ] && fork=(-fork="$FUZZ_FORK" -ignore_crashes=0)
  "${timer[@]}" "$bin/$t" "$work/corpus/$t" -max_total_time="$secs" "${fork[@]}" \
    -rss_limit_mb=2048 -timeout=30 -artifact_prefix="artifacts/$t/" >"$work/$t.log" 2>&1 || status=$?
  cp "$work/$t.log" "artifacts/$t/run.log"
  local cpu
  cpu="$(awk '/^[0-9.]+ [0-9.]+$/ { printf "%.0f", $1 + $2 }' "$work/$t.cpu" 2>/dev/null || true)"
  if [ "$status" -eq 0 ]; then
    local summary
    summary="$(grep -E '^#[0-9]+.*DONE' "$work/$t.log" | tail -1 | sed 's/ *lim:.*exec\/s/ exec\/s/' || true)"
    [ -n "$summary" ] || summary="$(grep -E '^#[0-9]+:? ' "$work/$t.log" | tail -1 || true)"
    echo "fuzz $t: $summary," \
      "$((SECONDS - start)) s wall, ${cpu:-?} s CPU"
  else
    echo "fuzz $t: FAILED"; grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$work/$t.log" | head -8
    return 1
  fi
}
failed=0
jobs="${FUZZ_JOBS:-2}"
for ((i = 0; i < ${#targets[@]}; i += jobs)); do
  pids=()
  for t in "${targets[@]:i:jobs}"; do run_one "$t" & pids+=($!); done
  for p in "${pids[@]}"; do wait "$p" || failed=1; done
done
exit "$failed"
