#!/usr/bin/env bash
# Builds and boots the VM rig: Debian's kernel with its CAN and USB-gadget modules, busybox,
# can-utils, the given test programs and their shared libraries, in an initramfs booted by
# qemu-system-x86_64 (software emulation, no KVM needed). The guest runs GUEST_SCRIPT and powers
# off; its console (the per-suite result lines the host tests parse) goes to WORK/console.log.
#
#   vm-rig.sh --work DIR --guest-script FILE [--cache DIR] [--timeout S] [--file SRC[:DEST]]... PROGRAM...
#
# PROGRAMs land in /bin of the guest. The kernel package (linux-image-amd64's dependency) is
# fetched once with `apt-get download` into the cache (default /var/cache/lidar-hil-vm) and
# unpacked with `dpkg -x`; nothing is installed on the host. Exit status: 0 when the guest ran
# to its end, 2 when something the rig needs is missing (the message names it), 1 otherwise.
set -euo pipefail

cache=${LIDAR_HIL_VM_CACHE:-/var/cache/lidar-hil-vm}
work=""
guest_script=""
timeout_s=240
files=()
programs=()
while [ $# -gt 0 ]; do
  case "$1" in
    --work) work=$2; shift 2 ;;
    --cache) cache=$2; shift 2 ;;
    --guest-script) guest_script=$2; shift 2 ;;
    --timeout) timeout_s=$2; shift 2 ;;
    --file) files+=("$2"); shift 2 ;;
    -*) echo "vm-rig: unknown option $1" >&2; exit 1 ;;
    *) programs+=("$1"); shift ;;
  esac
done
[ -n "$work" ] && [ -n "$guest_script" ] || { echo "vm-rig: --work and --guest-script are required" >&2; exit 1; }

missing() { echo "vm-rig: MISSING: $*" >&2; exit 2; }
command -v qemu-system-x86_64 >/dev/null || missing "qemu-system-x86_64 (Debian package qemu-system-x86; scripts/install-deps.sh)"
busybox=/bin/busybox
applets=$([ -x "$busybox" ] && "$busybox" --list || true)  # not piped into grep -q: SIGPIPE under pipefail
grep -qx cpio <<<"$applets" || missing "a busybox with cpio at /bin/busybox (Debian package busybox-static)"
ldd_out=$(ldd "$busybox" 2>&1 || true)
grep -q "not a dynamic" <<<"$ldd_out" || missing "a static busybox (Debian package busybox-static; busybox is dynamically linked)"
can_utils=(candump cansend canplayer isotpsend isotprecv)
for t in "${can_utils[@]}"; do
  command -v "$t" >/dev/null || missing "$t (Debian package can-utils)"
done
# tc (iproute2) puts a plug qdisc on a vcan to fill its transmit queue (the ENOBUFS tests).
tc_bin=$(command -v tc || true)
[ -n "$tc_bin" ] || missing "tc (Debian package iproute2)"
for p in "${programs[@]}"; do [ -x "$p" ] || missing "test program $p (build it first)"; done
[ -f "$guest_script" ] || missing "guest script $guest_script"

rm -f "$work/console.log"
mkdir -p "$work"

# --- the kernel, fetched once -------------------------------------------------------------
mkdir -p "$cache"
deb=$(ls "$cache"/linux-image-*-amd64_*.deb 2>/dev/null | sort | tail -n 1 || true)
if [ -z "$deb" ]; then
  pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-/ {print $2; exit}')
  if [ -z "$pkg" ] && [ "$(id -u)" -eq 0 ]; then  # empty package lists (a fresh CI image)
    apt-get update -q >&2 || true
    pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-/ {print $2; exit}')
  fi
  [ -n "$pkg" ] || missing "the kernel package: apt-cache knows no linux-image-amd64 (run apt-get update)"
  echo "vm-rig: downloading $pkg into $cache" >&2
  (cd "$cache" && apt-get download "$pkg" >&2) || missing "the kernel package $pkg (apt-get download failed: offline?)"
  deb=$(ls "$cache"/linux-image-*-amd64_*.deb | sort | tail -n 1)
fi
kdir="$cache/unpacked-$(basename "$deb" .deb)"
if [ ! -d "$kdir/boot" ]; then
  rm -rf "$kdir.tmp" && mkdir -p "$kdir.tmp"
  dpkg -x "$deb" "$kdir.tmp" && mv "$kdir.tmp" "$kdir"
fi
vmlinuz=$(ls "$kdir"/boot/vmlinuz-* | head -n 1)
kver=$(basename "$vmlinuz" | sed 's/^vmlinuz-//')
moddir="$kdir/lib/modules/$kver/kernel"

# --- the initramfs ------------------------------------------------------------------------
root="$work/root"
rm -rf "$root" && mkdir -p "$root"/{bin,sbin,dev,proc,sys,tmp,etc,lib/modules,lib64,usr/lib,results,work}
cp "$busybox" "$root/bin/busybox"
copy_with_libs() {  # copy_with_libs SRC DEST_DIR (a script has no libraries: ldd fails on it)
  cp "$1" "$2/"
  { ldd "$1" 2>/dev/null || true; } | awk '/=>/ {print $3} /^\s*\/lib64/ {print $1}' | while read -r lib; do
    [ -f "$lib" ] || continue
    mkdir -p "$root$(dirname "$lib")"
    [ -f "$root$lib" ] || cp -L "$lib" "$root$lib"
  done
}
for t in "${can_utils[@]}"; do copy_with_libs "$(command -v "$t")" "$root/bin"; done
# busybox's own tc knows no plug qdisc, and its sh runs its applets before PATH: iproute2's tc
# goes to /usr/local/bin, where the tests call it by path.
mkdir -p "$root/usr/local/bin" && copy_with_libs "$tc_bin" "$root/usr/local/bin"
for p in "${programs[@]}"; do copy_with_libs "$p" "$root/bin"; done
for f in "${files[@]}"; do
  src=${f%%:*}; dest=${f#*:}; [ "$dest" = "$f" ] && dest=/work/$(basename "$src")
  mkdir -p "$root$(dirname "$dest")" && cp -r "$src" "$root$dest"
done
# the dynamic loader, wherever ldd put it
[ -f "$root/lib64/ld-linux-x86-64.so.2" ] || cp -L /lib64/ld-linux-x86-64.so.2 "$root/lib64/"
modules=(net/can/can.ko drivers/net/can/dev/can-dev.ko net/can/can-raw.ko drivers/net/can/vcan.ko
         net/can/can-isotp.ko fs/configfs/configfs.ko drivers/usb/common/usb-common.ko
         drivers/usb/core/usbcore.ko drivers/usb/mon/usbmon.ko drivers/usb/roles/roles.ko
         drivers/usb/gadget/udc/udc-core.ko drivers/usb/gadget/libcomposite.ko
         drivers/usb/gadget/udc/dummy_hcd.ko drivers/usb/gadget/function/usb_f_fs.ko
         net/sched/sch_plug.ko)
mkdir -p "$root/lib/modules/kernel"
for m in "${modules[@]}"; do
  [ -f "$moddir/$m" ] || missing "kernel module $m in $(basename "$deb")"
  cp "$moddir/$m" "$root/lib/modules/kernel/"
done
cp "$guest_script" "$root/guest.sh"
cat > "$root/init" <<INIT
#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin:/sbin:/usr/local/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp
echo "@@VM-KERNEL \$(uname -r)"
for m in ${modules[*]}; do
  insmod /lib/modules/kernel/\$(basename \$m) || echo "@@VM-ERROR insmod \$m"
done
ip link set lo up
ip link add dev vcan0 type vcan && ip link set vcan0 mtu 72 && ip link set vcan0 up || echo "@@VM-ERROR vcan0"
ip link add dev vcan1 type vcan && ip link set vcan1 up || echo "@@VM-ERROR vcan1"
mount -t configfs none /sys/kernel/config || echo "@@VM-ERROR configfs"
cd /work
sh /guest.sh
echo "@@VM-DONE"
poweroff -f
INIT
chmod +x "$root/init"
(cd "$root" && find . | "$busybox" cpio -o -H newc 2>/dev/null | gzip -1 > "$work/initrd.gz")

# --- boot ---------------------------------------------------------------------------------
echo "vm-rig: booting $kver with $(du -h "$work/initrd.gz" | cut -f1) initramfs" >&2
set +e
timeout "$timeout_s" qemu-system-x86_64 -m 1024 -smp 2 -nographic -no-reboot -cpu max \
  -kernel "$vmlinuz" -initrd "$work/initrd.gz" \
  -append "console=ttyS0 quiet panic=-1 usbcore.autosuspend=-1" </dev/null | tee "$work/console.log"
rc=${PIPESTATUS[0]}
set -e
if [ "$rc" -eq 124 ]; then echo "vm-rig: the guest did not power off within ${timeout_s} s" >&2; exit 1; fi
grep -q "@@VM-DONE" "$work/console.log" || { echo "vm-rig: the guest script did not run to its end" >&2; exit 1; }
exit 0
