#!/bin/sh
# lidar-hil-replay against a target process: a landing recorded with `lidar-hil-land --record`
# (the in-process target) is replayed to lidar-hil-target configured as the landing's
# (`--print-target-args`), which must answer as recorded, and (unless `same`) to one configured
# for another scene (scene seed 8: another pre-planned site), which must not. POSIX sh (it also
# runs in the VM rig's busybox).
#   replay.sh LAND TARGET REPLAY udp [same]     the loopback landing's pcap, over UDP on 127.0.0.1;
#                                               and (unless `same`) captures by dumpcap on `lo`
#                                               of a landing against a target process
#   replay.sh LAND TARGET REPLAY canfd [same]   a CAN FD landing on vcan0 (pcap), over vcan0
#   replay.sh LAND TARGET REPLAY can [same]     a classic CAN landing on vcan0 (candump log)
#   replay.sh LAND TARGET REPLAY usb [same]     a USB landing (usbmon pcap), the replay the gadget
#                                               and the target its libusb host
set -u
land=$1
target=$2
replay=$3
kind=$4
which=${5:-both}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
rc=0

case "$kind" in
  udp) link=loopback; record="$out/landing.pcap" ;;
  canfd) link=canfd; record="$out/landing.pcap" ;;
  can) link=can; record="$out/landing.log" ;;
  usb) link=usb; record="$out/landing.pcap" ;;
  *) echo "replay: lidar-hil-replay test: unknown kind $kind"; exit 2 ;;
esac
"$land" --link "$link" --quiet --no-images --report "$out/report" --record "$record" \
  >"$out/land.txt" || { cat "$out/land.txt"; echo "replay: lidar-hil-land failed"; exit 1; }
grep "recorded" "$out/land.txt"

free_ports() {
  python3 -c 'import socket
s=[socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])'
}

# replay_to NAME EXPECTED_EXIT [--set field=value ...]: a target configured by those settings
# (and given $target_extra, its own options), the replay waiting up to $reply_timeout s.
target_extra=""
reply_timeout=20
replay_to() {
  name=$1
  want=$2
  shift 2
  if [ "$kind" = udp ]; then
    ports=$(free_ports)
    replay_link="udp:${ports% *}:${ports#* }"
    target_link="udp:${ports#* }:${ports% *}"
  elif [ "$kind" = usb ]; then
    replay_link="usb-gadget"  # the host (the target, started first) waits for it
    target_link="usb-host"
  else
    replay_link="$kind:vcan0"
    target_link="$kind:vcan0"
  fi
  args=$("$land" --print-target-args "$@") || return 1
  # shellcheck disable=SC2086 # the arguments are words without spaces
  "$target" --link "$target_link" $args $target_extra >"$out/$name-target.txt" 2>&1 &
  pid=$!
  sleep 0.5  # the target's socket open before the first message (CAN has no connection)
  got=0
  "$replay" "$record" --link "$replay_link" --reply-timeout "$reply_timeout" --json "$out/$name.json" \
    >"$out/$name.txt" || got=$?
  sed "s/^/$name: /" "$out/$name.txt"
  if [ "$got" -ne "$want" ]; then
    echo "replay: lidar-hil-replay against the $name target exit $got, expected $want"
    rc=1
  fi
  if [ "$want" -eq 0 ]; then verdict=true; else verdict=false; fi
  if ! grep -q "\"identical\": $verdict" "$out/$name.json"; then
    echo "replay: lidar-hil-replay --json against the $name target does not say identical: $verdict"
    rc=1
  fi
  sleep 0.5
  kill "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  return 0
}

replay_to same 0
if [ "$which" = same ]; then
  [ "$rc" -eq 0 ] && echo "replay: the landing's target answered as recorded"
else
  replay_to other_scene 1 --set scene.seed=8
  # Its changed commands are each paired with the recorded one for the same NavState.
  grep -q '"missing": 0' "$out/other_scene.json" && grep -q '"extra": 0' "$out/other_scene.json" ||
    { echo "replay: the other scene's target: answers missing or extra"; rc=1; }
  # A target losing one of its frames (its 300th, a ThrustCommand): that command is missing, every
  # other answer as recorded (the rest is not shifted).
  target_extra="--faults burst=300:1"
  reply_timeout=4
  replay_to lost_frame 1
  target_extra=""
  reply_timeout=20
  grep -q '"missing": 1' "$out/lost_frame.json" && grep -q '"changed": 0' "$out/lost_frame.json" &&
    grep -q '"extra": 0' "$out/lost_frame.json" ||
    { echo "replay: the target losing a frame: not exactly one answer missing"; rc=1; }
  if [ "$kind" = udp ]; then
    # Recordings made by another tool: dumpcap on `lo` (Ethernet link type, the wire's order)
    # during a landing against a target process, as classic pcap (-P) and as pcapng (dumpcap's
    # and Wireshark's default), both at once.
    ports=$(free_ports)
    a=${ports% *}
    b=${ports#* }
    dumpcap -i lo -P -q -f "udp port $a or udp port $b" -w "$out/captured.pcap" \
      2>"$out/dumpcap.txt" &
    dpid=$!
    dumpcap -i lo -q -f "udp port $a or udp port $b" -w "$out/captured.pcapng" \
      2>"$out/dumpcap-ng.txt" &
    npid=$!
    for _ in 1 2 3 4 5 6 7 8 9 10; do
      grep -q "Capturing on" "$out/dumpcap.txt" && grep -q "Capturing on" "$out/dumpcap-ng.txt" &&
        break
      sleep 0.5
    done
    args=$("$land" --print-target-args) || exit 1
    # shellcheck disable=SC2086 # the arguments are words without spaces
    "$target" --link "udp:$b:$a" $args >"$out/captured-target.txt" 2>&1 &
    tpid=$!
    "$land" --target-link "udp:$a:$b" --quiet --no-images --report "$out/captured-report" \
      >"$out/captured-land.txt" || { cat "$out/captured-land.txt"; rc=1; }
    wait "$tpid"
    sleep 0.5
    kill -INT "$dpid" "$npid" 2>/dev/null
    wait "$dpid" "$npid"
    if ! grep -q "Capturing on" "$out/dumpcap.txt" || ! grep -q "Capturing on" "$out/dumpcap-ng.txt"; then
      cat "$out/dumpcap.txt" "$out/dumpcap-ng.txt"
      echo "replay: lidar-hil-replay test: dumpcap did not capture on lo (scripts/install-deps.sh; as root)"
      rc=1
    else
      record="$out/captured.pcap"
      replay_to dumpcap_capture 0
      record="$out/captured.pcapng"
      replay_to dumpcap_pcapng_capture 0
    fi
  fi
  [ "$rc" -eq 0 ] && echo "replay: the landing's target answered as recorded, another scene's did not"
fi
exit $rc
