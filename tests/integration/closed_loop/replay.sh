#!/bin/sh
# lidar-hil-replay against a target process: a landing recorded with `lidar-hil-land --record`
# (the in-process target, over the loopback) is replayed over UDP on 127.0.0.1 to lidar-hil-target
# configured as the landing's (`--print-target-args`), which must answer as recorded, and to one
# configured for another scene (scene seed 8: another pre-planned site), which must not.
#   replay.sh LAND TARGET REPLAY
set -u
land=$1
target=$2
replay=$3
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
rc=0

"$land" --quiet --no-images --report "$out/report" --record "$out/landing.pcap" >"$out/land.txt" ||
  { cat "$out/land.txt"; echo "replay: lidar-hil-land failed"; exit 1; }

# replay_to NAME EXPECTED_EXIT [--set field=value ...]: a target configured by those settings.
replay_to() {
  name=$1
  want=$2
  shift 2
  ports=$(python3 -c 'import socket
s=[socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])')
  a=${ports% *}
  b=${ports#* }
  args=$("$land" --print-target-args "$@") || return 1
  # shellcheck disable=SC2086 # the arguments are words without spaces
  "$target" --link "udp:$b:$a" $args >"$out/$name-target.txt" 2>&1 &
  pid=$!
  got=0
  "$replay" "$out/landing.pcap" --link "udp:$a:$b" --reply-timeout 20 >"$out/$name.txt" || got=$?
  sed "s/^/$name: /" "$out/$name.txt"
  if [ "$got" -ne "$want" ]; then
    echo "replay: lidar-hil-replay against the $name target exit $got, expected $want"
    rc=1
  fi
  sleep 0.5
  kill "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  return 0
}

replay_to same 0
replay_to other_scene 1 --set scene.seed=8
if [ "$rc" -eq 0 ]; then
  echo "replay: the landing's target answered as recorded, another scene's did not"
fi
exit $rc
