#!/usr/bin/env bash
# Runs every fuzz target (fuzz/fuzz_targets/) for a bounded time each: coverage-guided
# libFuzzer through `cargo fuzz` on the nightly toolchain (the project's own build stays on
# stable). Overflow checks are on (`--debug-assertions`): a wrapped integer is a crash.
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]      (default 300 s, every target)
#
# Environment: FUZZ_JOBS (targets run at once, default 1), FUZZ_RSS_MB (memory a run may
# use before it counts as a crash, default 2048). Each target's corpus grows in
# fuzz/corpus/TARGET (started from fuzz/seeds/TARGET); a crash, a timeout or an
# out-of-memory input is kept in fuzz/artifacts/TARGET and the script exits non-zero.
# A summary line per target (executions, corpus, crashes) goes to fuzz/last-run.txt.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

seconds="${1:-300}"
shift || true
jobs="${FUZZ_JOBS:-1}"
rss="${FUZZ_RSS_MB:-2048}"

if ! rustup toolchain list | grep -q '^nightly'; then
  rustup toolchain install nightly --profile minimal
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  cargo +nightly install cargo-fuzz --locked
fi

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo +nightly fuzz list)
fi
# One build of every target; its own target folder (the instrumented build shares nothing
# with the project's).
cargo +nightly fuzz build -O --debug-assertions --sanitizer none --codegen-units 16

# The project's own files a target starts from (beside fuzz/seeds/TARGET, which holds
# small outputs of stackplay's commands: a dataset, VoxSim logs, a plan, a policy.json).
seeds_of() {
  case $1 in
    scene_ron) echo ../scenes/*.ron ;;
    object_ron) echo ../assets/objects/*.ron ;;
    obj_mesh) echo ../assets/objects/*.obj ;;
    study_ron) echo ../studies/paper.ron ;;
    sweep_ron) echo ../studies/seeds*.ron ;;
    suite_ron) echo ../assets/suites/*.ron ;;
    window_script) echo ../docs/*.ron ;;
  esac
}

run_one() {
  local t=$1 seconds=$2 rss=$3
  mkdir -p "corpus/$t" "artifacts/$t"
  # shellcheck disable=SC2046
  for f in $(seeds_of "$t") seeds/"$t"/*; do
    [ -f "$f" ] && cp -n "$f" "corpus/$t/seed-$(basename "$f")"
  done
  local log="artifacts/$t/fuzz.log"
  set +e
  cargo +nightly fuzz run -O --debug-assertions --sanitizer none --codegen-units 16 "$t" "corpus/$t" -- \
    -max_total_time="$seconds" -rss_limit_mb="$rss" -timeout=20 \
    -print_final_stats=1 >"$log" 2>&1
  local rc=$?
  set -e
  local execs corpus crashes
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  corpus=$(find "corpus/$t" -type f | wc -l)
  crashes=$(find "artifacts/$t" -type f ! -name fuzz.log | wc -l)
  echo "$t: ${seconds} s, ${execs:-?} executions, corpus ${corpus}, crashes ${crashes}, exit ${rc}"
}
export -f run_one seeds_of

printf '%s\n' "${targets[@]}" |
  xargs -P "$jobs" -I{} bash -c 'run_one "$@"' _ {} "$seconds" "$rss" | tee last-run.txt
! grep -q 'crashes [1-9]\|exit [1-9]' last-run.txt
