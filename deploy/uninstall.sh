#!/usr/bin/env bash
# Removes what install.sh installed (idempotent). Configurations in /etc/trolley stay unless
# --purge.   deploy/uninstall.sh [--prefix DIR] [--dry-run] [--purge]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
prefix=/ dry=0 purge=0
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) prefix="$2"; shift 2 ;;
    --dry-run) dry=1; shift ;;
    --purge) purge=1; shift ;;
    *) echo "uninstall.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
run() { if [ "$dry" = 1 ]; then echo "+ $*"; else "$@"; fi; }
if [ "$prefix" = / ]; then
  run systemctl disable --now trolley.target trolley-vn300.service trolley-pacmod.service trolley-estimator.service trolley-foxglove.service trolley-link.service || true
fi
files=(/usr/local/bin/trolley /usr/local/bin/trolley-vn300 /usr/local/bin/trolley-pacmod /usr/local/bin/trolley-estimator /usr/local/bin/trolley-foxglove
       /usr/local/bin/iox2-link-tunnel-zenoh
       /etc/udev/rules.d/99-trolley-vectornav.rules /etc/systemd/network/80-trolley-can0.network /usr/lib/sysusers.d/trolley.conf
       /usr/local/lib/libtrolley.so /usr/local/lib/libtrolley.so.0 /usr/local/lib/libtrolley.a
       /usr/local/lib/pkgconfig/trolley.pc /usr/local/lib/cmake/trolley/trolleyConfig.cmake
       /usr/local/lib/cmake/trolley/trolleyConfigVersion.cmake)
for f in "$prefix"/usr/local/lib/libtrolley.so.*.*; do [ -e "$f" ] && files+=("${f#"$prefix"}"); done
for h in "$here"/../shared/client-c/include/trolley/*; do files+=("/usr/local/include/trolley/$(basename "$h")"); done
for u in "$here"/systemd/*; do files+=("/etc/systemd/system/$(basename "$u")"); done
for f in "${files[@]}"; do if [ -e "$prefix$f" ] || [ -L "$prefix$f" ]; then run rm -f "$prefix$f"; fi; done
[ "$purge" = 1 ] && [ -d "$prefix/etc/trolley" ] && run rm -rf "$prefix/etc/trolley"
[ "$prefix" = / ] && run systemctl daemon-reload
echo "uninstalled"
