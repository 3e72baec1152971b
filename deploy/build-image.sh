#!/usr/bin/env bash
# Builds the `nashtrack:local` image FROM scratch out of the host's cargo
# build output, so Zenoh is never compiled a second time.
#   NASHTRACK_BIN=path/to/nashtrack deploy/build-image.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${NASHTRACK_BIN:-}"
if [ -z "$bin" ]; then
  # The newest of the release and debug builds.
  bin=$(ls -t target/release/nashtrack target/debug/nashtrack 2>/dev/null | head -n 1)
fi
if [ -z "$bin" ]; then
  echo "building nashtrack (cargo build -p nashtrack)"
  cargo build -p nashtrack
  bin=target/debug/nashtrack
fi
ctx="$(mktemp -d)"
trap 'rm -rf "$ctx"' EXIT
cp "$bin" "$ctx/nashtrack"
# The dynamic loader and every shared object the binary needs.
for lib in $(ldd "$bin" | awk '/=>/ { print $3 } /ld-linux/ { print $1 }'); do
  mkdir -p "$ctx$(dirname "$lib")"
  cp -L "$lib" "$ctx$lib"
done
mkdir -p "$ctx/etc" "$ctx/tmp" "$ctx/out"
printf 'hosts: files dns\n' > "$ctx/etc/nsswitch.conf"
echo "image from $bin ($(du -sh "$ctx" | cut -f1) of files)"
DOCKER_BUILDKIT=0 docker build -q -t nashtrack:local -f deploy/Dockerfile "$ctx" >/dev/null
docker image ls nashtrack:local --format '{{.Repository}}:{{.Tag}} {{.Size}}'
