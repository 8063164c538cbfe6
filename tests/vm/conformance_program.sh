#!/bin/sh
# Inside the VM rig: lidar-hil-conformance against the lidar-hil-target program, each a process of
# its own, as a third-party flight computer would be checked. The exit status is the checker's
# (0: every check passed), and 1 if the target did not end on the checker's closing Status
# within 5 s.
#   conformance_program.sh TARGET_LINK CHECKER_LINK    (canfd:vcan0 canfd:vcan0, usb-host usb-gadget)
/bin/lidar-hil-target --link "$1" --site 0,0,0 &
target=$!
/bin/lidar-hil-conformance --link "$2" --deadline 5
rc=$?
for _ in 1 2 3 4 5 6 7 8 9 10; do
  kill -0 "$target" 2>/dev/null || break
  sleep 0.5
done
if kill -0 "$target" 2>/dev/null; then
  echo "conformance_program: lidar-hil-target still running 5 s after the closing Status"
  kill "$target"
  rc=1
fi
wait "$target"
exit $rc
