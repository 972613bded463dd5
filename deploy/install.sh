#!/usr/bin/env bash
# Installs trolley on a vehicle computer (idempotent): binaries, systemd units, the udev rule,
# the can0 network file, the trolley system user, and the default configurations (existing ones
# in /etc/trolley are kept), and the client SDK for controllers (libtrolley, its headers,
# trolley.pc and the CMake package) under /usr/local.
#   deploy/install.sh [--prefix DIR] [--dry-run] [--bin-dir target/release] [--sdk]
#                     [--with-link [--link-bin PATH]]
# --sdk installs only the client SDK (a developer machine that runs no services; the examples
# stage it into target/sdk this way). --with-link also installs iceoryx2's Zenoh link, pinned
# (iox2-link-tunnel-zenoh 0.10.0: PATH, else target/tools/bin, else cargo install), its Zenoh
# configurations in /etc/trolley/zenoh, and enables trolley-link.service. With --prefix other
# than /, nothing is started or reloaded (used by CI into a temporary root).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
prefix=/ dry=0 bindir="$here/../target/release" sdk_only=0 with_link=0 linkbin=""
link_crate=iceoryx2-integrations-zenoh-link-tunnel-cli@=0.10.0
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) prefix="$2"; shift 2 ;;
    --dry-run) dry=1; shift ;;
    --bin-dir) bindir="$2"; shift 2 ;;
    --sdk) sdk_only=1; shift ;;
    --with-link) with_link=1; shift ;;
    --link-bin) linkbin="$2"; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "install.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
run() { if [ "$dry" = 1 ]; then echo "+ $*"; else "$@"; fi; }
put() { # put MODE SRC DEST [keep]
  local dest="$prefix$3"
  if [ "${4:-}" = keep ] && [ -e "$dest" ]; then echo "keeping $3"; return; fi
  if [ -e "$dest" ] && cmp -s "$2" "$dest"; then return; fi
  run install -D -m "$1" "$2" "$dest"
}
install_sdk() { # the client library for C, C++ and Python consumers, relocatable
  local lib="$bindir/libtrolley_c.so" version
  for f in "$lib" "$bindir/libtrolley_c.a"; do
    [ -f "$f" ] || { echo "install.sh: $f missing (cargo build --release -p trolley-c)" >&2; exit 2; }
  done
  version="$(sed -n 's/^version = "\(.*\)"/\1/p' "$here/../Cargo.toml" | head -1)"
  put 0755 "$lib" "/usr/local/lib/libtrolley.so.$version"
  run ln -sfn "libtrolley.so.$version" "$prefix/usr/local/lib/libtrolley.so.0"
  run ln -sfn "libtrolley.so.0" "$prefix/usr/local/lib/libtrolley.so"
  put 0644 "$bindir/libtrolley_c.a" /usr/local/lib/libtrolley.a
  for h in "$here"/../shared/client-c/include/trolley/*; do
    put 0644 "$h" "/usr/local/include/trolley/$(basename "$h")"
  done
  local tmp; tmp="$(mktemp -d)"
  sed "s/@VERSION@/$version/" "$here/sdk/trolley.pc.in" > "$tmp/trolley.pc"
  sed "s/@VERSION@/$version/" "$here/sdk/trolleyConfigVersion.cmake.in" > "$tmp/trolleyConfigVersion.cmake"
  put 0644 "$tmp/trolley.pc" /usr/local/lib/pkgconfig/trolley.pc
  put 0644 "$here/sdk/trolleyConfig.cmake" /usr/local/lib/cmake/trolley/trolleyConfig.cmake
  put 0644 "$tmp/trolleyConfigVersion.cmake" /usr/local/lib/cmake/trolley/trolleyConfigVersion.cmake
  rm -rf "$tmp"
  if [ "$prefix" = / ]; then run ldconfig; fi
}
install_sdk
if [ "$sdk_only" = 1 ]; then
  echo "client SDK installed into ${prefix%/}/usr/local (pkg-config trolley, find_package(trolley))"
  exit 0
fi
for b in trolley trolley-vn300 trolley-pacmod trolley-estimator trolley-foxglove; do
  [ -x "$bindir/$b" ] || { echo "install.sh: $bindir/$b missing (cargo build --release --workspace)" >&2; exit 2; }
  put 0755 "$bindir/$b" "/usr/local/bin/$b"
done
for u in "$here"/systemd/*; do put 0644 "$u" "/etc/systemd/system/$(basename "$u")"; done
put 0644 "$here/udev/99-trolley-vectornav.rules" /etc/udev/rules.d/99-trolley-vectornav.rules
put 0644 "$here/network/80-trolley-can0.network" /etc/systemd/network/80-trolley-can0.network
put 0644 "$here/sysusers/trolley.conf" /usr/lib/sysusers.d/trolley.conf
for c in "$here"/config/*.toml; do put 0644 "$c" "/etc/trolley/$(basename "$c")" keep; done
install_link() { # the pinned Zenoh link binary and the Zenoh configurations
  if [ -z "$linkbin" ] && [ -x "$here/../target/tools/bin/iox2-link-tunnel-zenoh" ]; then
    linkbin="$here/../target/tools/bin/iox2-link-tunnel-zenoh"
  fi
  if [ -z "$linkbin" ]; then
    local tmp; tmp="$(mktemp -d)"
    run cargo install --locked --root "$tmp" "$link_crate"
    linkbin="$tmp/bin/iox2-link-tunnel-zenoh"
  fi
  if [ "$dry" = 0 ] && ! "$linkbin" --version | grep -q ' 0\.10\.0'; then
    echo "install.sh: $linkbin is not the pinned link 0.10.0" >&2; exit 2
  fi
  put 0755 "$linkbin" /usr/local/bin/iox2-link-tunnel-zenoh
  for z in "$here"/link/*.json5; do put 0644 "$z" "/etc/trolley/zenoh/$(basename "$z")" keep; done
}
if [ "$with_link" = 1 ]; then install_link; fi
if [ "$prefix" = / ]; then
  run systemd-sysusers /usr/lib/sysusers.d/trolley.conf
  run systemctl daemon-reload
  run udevadm control --reload
  run systemctl enable trolley.target trolley-vn300.service trolley-pacmod.service trolley-estimator.service trolley-foxglove.service
  if [ "$with_link" = 1 ]; then run systemctl enable trolley-link.service; fi
  echo "installed; start with: systemctl start trolley.target"
else
  echo "installed into $prefix"
fi
