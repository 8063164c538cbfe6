#!/bin/sh
# lidar-hil-land against an external target: lidar-hil-target started by hand, as a flight
# computer would be, configured with `lidar-hil-land --print-target-args`, on the other end of a
# link; the landing must be the in-process target's to the printed digit, and the target must end
# on the session's closing Status. POSIX sh (it also runs in the VM rig's busybox).
#   external_target.sh LAND TARGET udp              two free ports on 127.0.0.1 (python3)
#   external_target.sh LAND TARGET LAND_LINK TARGET_LINK      e.g. canfd:vcan0 canfd:vcan0
set -u
land=$1
target=$2
if [ "$3" = udp ]; then
  ports=$(python3 -c 'import socket
s=[socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])')
  set -- "$1" "$2" "udp:${ports% *}:${ports#* }" "udp:${ports#* }:${ports% *}"
fi
land_link=$3
target_link=$4
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

args=$("$land" --print-target-args) || exit 1
# shellcheck disable=SC2086 # the arguments are words without spaces
"$target" --link "$target_link" $args &
pid=$!
rc=0
"$land" --target-link "$land_link" --report "$out/external" --quiet --no-images \
  --set reply_timeout_s=60 \
  >"$out/external.txt" || rc=$?
cat "$out/external.txt"
if [ "$rc" -ne 0 ]; then
  echo "external_target: lidar-hil-land exit $rc (0: landed safely)"
fi
for _ in 1 2 3 4 5 6 7 8 9 10; do
  kill -0 "$pid" 2>/dev/null || break
  sleep 0.5
done
if kill -0 "$pid" 2>/dev/null; then
  echo "external_target: lidar-hil-target still running 5 s after the closing Status"
  kill "$pid"
  rc=1
fi
wait "$pid"
target_rc=$?
if [ "$target_rc" -ne 0 ]; then
  echo "external_target: lidar-hil-target exit $target_rc (0: the session ended)"
  rc=1
fi

# The same landing with the target in-process.
"$land" --report "$out/thread" --quiet --no-images --set reply_timeout_s=60 >"$out/thread.txt" || true
a=$(grep -E "landed|truth there|touchdown:|redesignations" "$out/external.txt")
b=$(grep -E "landed|truth there|touchdown:|redesignations" "$out/thread.txt")
if [ -z "$a" ] || [ "$a" != "$b" ]; then
  echo "external_target: the landing differs from the in-process target's:"
  cat "$out/thread.txt"
  rc=1
else
  echo "external_target: the same landing as the in-process target's"
fi
exit $rc
