#!/usr/bin/env bash
# Every program refuses bad arguments with its documented exit status and a message naming the
# problem, before doing any work, and never crashes (a signal, or a sanitizer's report, in the
# fuzz build). Usage: bad_arguments.sh BIN_DIR (the build tree).
set -uo pipefail
bin=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
land=$bin/hil_bridge/lidar-hil-land
target=$bin/fsw_under_test/target/lidar-hil-target
conformance=$bin/hil_bridge/lidar-hil-conformance
replay=$bin/hil_bridge/lidar-hil-replay
campaign=$bin/hil_bridge/campaign/lidar-hil-campaign
scan=$bin/emulator/lidar/lidar-hil-scan
touch "$work/a_file"
failures=0
cases=0

# expect STATUS MESSAGE_PART PROGRAM ARGS...: the program exits STATUS within 30 s, and its
# output holds MESSAGE_PART.
expect() {
  local status=$1 part=$2; shift 2
  cases=$((cases + 1))
  local out code
  out=$(timeout 30 "$@" 2>&1 </dev/null)
  code=$?
  if [ "$code" -ne "$status" ] || [[ "$out" != *"$part"* ]]; then
    echo "FAIL: $(basename "$1") ${*:2}"
    echo "      exit $code (expected $status), output:"
    echo "$out" | head -n 5 | sed 's/^/        /'
    failures=$((failures + 1))
  fi
}

# lidar-hil-land: 1 for a bad argument or configuration.
expect 1 "not expected" "$land" --bogus
expect 1 "decimal digits" "$land" --seed -1
expect 1 "decimal digits" "$land" --seed abc
expect 1 "lidar.resolution" "$land" --set lidar.resolution=5
expect 1 "cannot create '$work/a_file'" "$land" --quiet --no-images --report "$work/a_file"
expect 0 "--seed 1 " "$land" --print-target-args
expect 0 "--max-roughness 0.4 " "$land" --print-target-args  # the fewest digits, not 17

# lidar-hil-target: 1 for a bad argument or configuration.
expect 1 "--link is required" "$target"
site=(--link udp:39101:39100 --site 1,2,3)
expect 1 "expected X,Y,Z" "$target" --link udp:39101:39100 --site 1,2,3,4
expect 1 "expected X,Y,Z" "$target" --link udp:39101:39100 --site "1,2,3 junk"
expect 1 "nan is not a number" "$target" "${site[@]}" --peer-timeout nan
expect 1 "nan is not a number" "$target" "${site[@]}" --clock-offset-limit nan
expect 1 "--max-thrust: -1" "$target" "${site[@]}" --max-thrust -1
expect 1 "--isp: 0" "$target" "${site[@]}" --isp 0
expect 1 "--fov-deg: -1" "$target" "${site[@]}" --fov-deg -1
expect 1 "decimal digits" "$target" "${site[@]}" --seed -1
expect 1 "decimal digits" "$target" "${site[@]}" --resolution 10.7

# lidar-hil-conformance: 2 for a bad argument.
expect 2 "not expected" "$conformance" --self --bogus
expect 2 "--deadline: nan" "$conformance" --self --deadline nan
expect 2 "--clock-offset-limit: 2" "$conformance" --self --clock-offset-limit 2
expect 2 "exactly one of" "$conformance"

# lidar-hil-replay: 2 for a bad argument or a recording it cannot read.
expect 2 "is a directory" "$replay" "$work" --list
expect 2 "--settle: nan" "$replay" "$work/a_file" --link udp:39101:39100 --settle nan
expect 2 "--reply-timeout: inf" "$replay" "$work/a_file" --link udp:39101:39100 --reply-timeout inf
expect 2 "--json $work/no/x.json: cannot write" "$replay" "$work/a_file" --list --json "$work/no/x.json"

# lidar-hil-campaign: 1 for an error.
expect 1 "subcommand" "$campaign"
expect 1 "unknown command 'bogus'" "$campaign" bogus
expect 1 "--jobs" "$campaign" run "$work/a_file" --out "$work/r.jsonl" --jobs 0
expect 1 "--run-timeout: nan" "$campaign" run "$work/a_file" --out "$work/r.jsonl" --run-timeout nan
: > "$work/empty.jsonl"
expect 1 "holds no campaign results (no header line" "$campaign" summary "$work/empty.jsonl"
echo '{"type": "run", "point": 0, "run": 0}' > "$work/not_results.jsonl"
expect 1 "holds no campaign results (no header line" "$campaign" summary "$work/not_results.jsonl"

# lidar-hil-scan: 2 for a bad option, before it scans (no file written).
expect 2 "--upscale" "$scan" --ply "$work/up.ply" --upscale 0
if [ -e "$work/up.ply" ]; then
  echo "FAIL: lidar-hil-scan wrote its point cloud before refusing --upscale 0"
  failures=$((failures + 1))
fi

# Whole numbers are decimal digits (not truncated, wrapped or read as hex); numbers are finite.
expect 2 "--lines = '10.7' is not a whole number" "$scan" --ply "$work/w.ply" --lines 10.7
expect 2 "--rays = '0x10' is not a whole number" "$scan" --ply "$work/w.ply" --rays 0x10
expect 2 "--fov = 'nan' is not a number" "$scan" --ply "$work/w.ply" --fov nan
expect 2 "--samples = 4001 is outside [1, 4000]" "$scan" --ply "$work/w.ply" --samples 4001

# lidar-hil-terrain: 2 for a bad option or value, 1 for a file it cannot read; windows clipped
# to the map.
terrain=$bin/emulator/terrain/lidar-hil-terrain
expect 2 "misses the map" "$terrain" hillshade --size 100 --window 1000,1000,2000,2000 --out "$work/t.png"
expect 2 "misses the map" "$terrain" safemap --size 100 --window -90,-90,-10,-10 --out "$work/t.png"
expect 2 "--seed = '-1' is not a whole number" "$terrain" info --seed -1
expect 2 "--epochs = '2.5' is not a whole number" "$terrain" info --epochs 2.5
expect 2 "--port = 65536 is outside [0, 65535]" "$terrain" serve --port 65536
expect 0 '"seed": 18446744073709551615' "$terrain" info --seed 18446744073709551615
expect 0 "usage: lidar-hil-terrain" "$terrain" hillshade --help
expect 1 "is a directory" "$terrain" info --dem "$work"
expect 0 "wrote $work/t.png: 1025 x 1025 px" "$terrain" hillshade --size 100 --window 0,0,inf,inf --out "$work/t.png"

echo "$((cases - failures)) of $cases cases as expected"
[ "$failures" -eq 0 ]
