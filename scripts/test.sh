#!/usr/bin/env bash
# Builds and runs every test of the project: unit, integration, conformance, vm and fuzz.
# Installs what it needs first (scripts/install-deps.sh, as root, idempotent).
#
#   scripts/test.sh                 # everything (what CI runs)
#   scripts/test.sh -L unit         # extra arguments go to the main ctest run
#
# Two builds: `release` (g++) runs every label but fuzz; `fuzz` (clang, libFuzzer, ASan+UBSan)
# runs the fuzz targets for a bounded time, then every unit and integration test (the closed
# loops, the replay and the campaigns among them; not the VM's, which need the main build's
# binaries) once more under the sanitizers. The last line sums every ctest run: "total: N
# passed, N failed".
set -uo pipefail
cd "$(dirname "$0")/.."
jobs=${JOBS:-$(nproc)}

scripts/install-deps.sh || exit 1

log_dir=build/test-logs
mkdir -p "$log_dir"
status=0

build() {  # build NAME PRESET: configure and build, or say why not (and fail the run)
  local name=$1 preset=$2
  echo "== $name: configure and build ($preset)"
  if ! cmake --preset "$preset" >"$log_dir/$name-configure.log" 2>&1; then
    cat "$log_dir/$name-configure.log"; echo "$name: configure failed"; status=1; return 1
  fi
  if ! cmake --build --preset "$preset" -j "$jobs" >"$log_dir/$name-build.log" 2>&1; then
    tail -n 80 "$log_dir/$name-build.log"; echo "$name: build failed"; status=1; return 1
  fi
}

check() {  # check NAME PRESET [ctest args...]: one ctest run, its log summed below
  local name=$1 preset=$2; shift 2
  echo "== $name: ctest"
  ctest --preset "$preset" -j "$jobs" "$@" 2>&1 | tee "$log_dir/$name-ctest.log"
  [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
}

rm -f "$log_dir"/*-ctest.log  # only this run's counts are summed
if build main release; then
  check main release "$@"
fi
if build fuzz fuzz; then
  check fuzz fuzz -L fuzz -V  # verbose: each target's executions and corpus size
  # The same clang ASan + UBSan build holds every unit and integration test: those once more,
  # under the sanitizers.
  check fuzz-unit fuzz -L 'unit|integration'
fi

passed=0; failed=0
for f in "$log_dir"/*-ctest.log; do
  [ -f "$f" ] || continue
  line=$(grep -E '[0-9]+% tests passed, [0-9]+ tests? failed out of [0-9]+' "$f" | tail -n 1)
  [ -n "$line" ] || continue
  f_n=$(sed -E 's/.* ([0-9]+) tests? failed out of ([0-9]+).*/\1/' <<<"$line")
  t_n=$(sed -E 's/.* ([0-9]+) tests? failed out of ([0-9]+).*/\2/' <<<"$line")
  passed=$((passed + t_n - f_n)); failed=$((failed + f_n))
done
[ "$status" -eq 0 ] || [ "$failed" -gt 0 ] || failed=1  # a failed build counts as a failure
echo
echo "total: $passed passed, $failed failed"
exit "$status"
