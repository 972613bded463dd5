#!/usr/bin/env bash
# Builds every example against the client SDK, as a user would (contract:
# docs/interfaces.md#6-consumers): installs the SDK into target/sdk with
# deploy/install.sh --sdk, then
#   target/examples/pose_listener_rs   cargo example of trolley-client
#   target/examples/pose_listener_c    cc ... $(pkg-config --cflags --libs trolley)
#   target/examples/pose_listener_cpp  CMake, find_package(trolley)   (+ path_follower_cpp)
#   target/examples/pose_listener_py   the trolley Python package in a venv (+ pose_logger_py)
# Installs the system tools it lacks (cc, c++, cmake, pkg-config, python3-venv) with apt.
# Incremental: a second run only rebuilds what changed.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
cd "$repo"
out=target/examples sdk="$repo/target/sdk"
mkdir -p "$out"

need=()
command -v cc >/dev/null || need+=(gcc libc6-dev)
command -v c++ >/dev/null || need+=(g++)
command -v cmake >/dev/null || need+=(cmake)
command -v pkg-config >/dev/null || need+=(pkg-config)
python3 -c 'import venv, ensurepip' 2>/dev/null || need+=(python3-venv)
if [ ${#need[@]} -gt 0 ]; then
  echo "build.sh: installing ${need[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

echo "-- the client SDK (libtrolley, headers, trolley.pc, CMake package) into target/sdk"
cargo build --release -q -p trolley-c
cargo build --release -q -p trolley-client --example pose_listener
deploy/install.sh --sdk --prefix "$sdk" --bin-dir target/release >/dev/null
prefix="$sdk/usr/local"
export PKG_CONFIG_PATH="$prefix/lib/pkgconfig"

echo "-- Rust"
cp -f target/release/examples/pose_listener "$out/pose_listener_rs"

echo "-- C (pkg-config)"
# shellcheck disable=SC2046
cc -std=c11 -O2 -Wall -Wextra -Werror examples/c/pose_listener.c -o "$out/pose_listener_c" \
  $(pkg-config --cflags --libs trolley) -lm

echo "-- C++ (CMake find_package)"
cmake -S examples/cpp -B target/examples/cmake-build -DCMAKE_PREFIX_PATH="$prefix" \
  -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build target/examples/cmake-build -j 2 >/dev/null
cp -f target/examples/cmake-build/pose_listener "$out/pose_listener_cpp"
cp -f target/examples/cmake-build/path_follower "$out/path_follower_cpp"

echo "-- Python (pip install ./python into a venv)"
venv="$out/venv"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
# numpy for to_numpy() and the logger; pip is quiet when everything is there already.
"$venv/bin/pip" install -q --disable-pip-version-check "./python[numpy]"
for py in pose_listener pose_logger; do
  cat > "$out/${py}_py" <<SH
#!/bin/sh
# Runs examples/python/$py.py with the trolley package of $venv and the SDK's libtrolley.
TROLLEY_LIBRARY="\${TROLLEY_LIBRARY:-$prefix/lib/libtrolley.so}" exec "$repo/$venv/bin/python" "$repo/examples/python/$py.py" "\$@"
SH
  chmod +x "$out/${py}_py"
done
echo "examples built in $out"
