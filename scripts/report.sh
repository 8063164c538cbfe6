#!/usr/bin/env bash
# Writes the project report (reports/report/index.html with PNG plots) and checks it in headless
# Chromium: the Monte Carlo campaigns (Table 2, Fig. 11, per hazard variant), the benchmarks'
# speed-against-error tables and plots, link throughput and bus load, and the machine and version.
#
#   scripts/report.sh                 # checked-in results: bench/*/results, campaigns/results
#   scripts/report.sh --run-benchmarks  # first re-run every benchmark here (--json), ~10 min
#   scripts/report.sh --out DIR
#
# Installs what it needs first (scripts/install-deps.sh, as root, idempotent).
set -euo pipefail
cd "$(dirname "$0")/.."
out=reports/report
run_benchmarks=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --run-benchmarks) run_benchmarks=1; shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "report.sh: unknown option '$1' (--out DIR, --run-benchmarks)" >&2; exit 2 ;;
  esac
done
scripts/install-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release --target lidar-hil-campaign -j "$(nproc)"
mkdir -p "$out"

bench_files=()
if [ "$run_benchmarks" = 1 ]; then
  cmake --build --preset release -j "$(nproc)"
  fresh="$out/bench"; mkdir -p "$fresh"
  b=build/release/bench
  run() { local name=$1; shift; echo "report.sh: $name"; "$@" --json >"$fresh/$name.jsonl"; bench_files+=("$fresh/$name.jsonl"); }
  run protocols "$b/protocols/protocols_bench"
  run terrain "$b/terrain/terrain_bench"
  run lidar_trace "$b/lidar/lidar_trace_bench"
  run lidar_scan "$b/lidar/lidar_scan_bench"
  run hazard_timing "$b/hazard/hazard_timing_bench"
  run hazard_accuracy "$b/hazard/hazard_accuracy_bench"
  run guidance "$b/guidance/guidance_bench"
  run fuel "$b/guidance/fuel_bench"
  run links "$b/links/links_bench"
  run landing "$b/landing/landing_bench"
else
  while IFS= read -r f; do bench_files+=("$f"); done < <(ls bench/*/results/*.jsonl 2>/dev/null | sort)
fi

# Each campaign's summary, from its JSON-lines results.
summaries=()
for f in campaigns/results/*.jsonl; do
  [ -e "$f" ] || continue
  s="$out/$(basename "${f%.jsonl}").summary.json"
  build/release/hil_bridge/campaign/lidar-hil-campaign summary "$f" --json "$s" >/dev/null
  summaries+=("$s")
done

machine="$out/machine.json"
/usr/bin/python3 - "$machine" <<'PY'
import json, os, platform, subprocess, sys
def sh(*cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
mem = next((l.split()[1] for l in open("/proc/meminfo") if l.startswith("MemTotal")), "0")
osr = dict(l.rstrip().split("=", 1) for l in open("/etc/os-release") if "=" in l)
json.dump({"lidar-hil version (git)": sh("git", "describe", "--always", "--dirty"),
           "commit date": sh("git", "log", "-1", "--format=%cI"),
           "operating system": osr.get("PRETTY_NAME", "?").strip('"'),
           "kernel": platform.release(), "processor": cpu, "cores": os.cpu_count(),
           "memory [GiB]": round(int(mem) / 2**20, 1),
           "compiler": sh("g++", "--version").splitlines()[0] if sh("g++", "--version") != "?" else "?",
           "cmake": sh("cmake", "--version").splitlines()[0],
           "load average when written": " ".join(open("/proc/loadavg").read().split()[:3])},
          open(sys.argv[1], "w"), indent=1)
PY
/usr/bin/python3 scripts/report/make_report.py --out "$out" --machine "$machine" \
  --bench "${bench_files[@]}" --campaign "${summaries[@]}"
scripts/report/check_report.sh "$out"
echo "report: $out/index.html"
