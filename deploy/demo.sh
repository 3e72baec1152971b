#!/usr/bin/env bash
# The multi-node demo: builds the image from nothing, runs a Zenoh router,
# the coordinator and N players (default 5), each in its own container on
# the compose network, to completion. Leaves deploy/out/trace.csv and the
# error figure deploy/out/errors.{svg,png}; exits with the coordinator's
# exit code. While it runs, the watch service serves the run's live page at
# http://127.0.0.1:8080/ ($NASHTRACK_WATCH_PORT to change the port).
#   N=8 deploy/demo.sh
set -uo pipefail
cd "$(dirname "$0")"
n="${N:-5}"
project="${COMPOSE_PROJECT:-nashtrack-demo}"
if [ "$n" != 5 ] || [ -n "${NASHTRACK_SETTINGS:-}${NASHTRACK_FAULTS:-}${NASHTRACK_INSECURE:-}${NASHTRACK_WATCH_PORT:-}" ]; then
  ./gen-compose.sh "$n" > out-compose.yaml
  file=out-compose.yaml
else
  file=compose.yaml
fi
mkdir -p out
rm -f out/trace.csv
bin="${NASHTRACK_BIN:-$(ls -t ../target/release/nashtrack ../target/debug/nashtrack 2>/dev/null | head -n 1)}"
if [ -z "$bin" ]; then
  (cd .. && cargo build -p nashtrack) || exit 1
  bin=../target/debug/nashtrack
fi
export NASHTRACK_BIN="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
./build-image.sh || exit 1
if [ "${NASHTRACK_INSECURE:-0}" != 1 ]; then
  # Fresh credentials for this run, mounted read-only into the containers.
  # The last run's are this script's own: `secrets` takes only a new folder.
  rm -rf out/secrets
  "$bin" secrets --dir out/secrets --players "$n" --host router >/dev/null || exit 1
fi
start=$(date +%s.%N)
docker-compose -p "$project" -f "$file" up --abort-on-container-exit --exit-code-from coordinator --no-color 2>&1 | grep --line-buffered -E '^coordinator|^watch|error' || true
code=$(docker inspect -f '{{.State.ExitCode}}' "${project}_coordinator_1" 2>/dev/null || echo 1)
end=$(date +%s.%N)
docker-compose -p "$project" -f "$file" down -v --remove-orphans >/dev/null 2>&1
printf 'compose run took %.1f s; coordinator exit code %s\n' "$(echo "$end - $start" | bc)" "$code"
if [ -s out/trace.csv ]; then
  "$bin" plot out/trace.csv --out out/errors
fi
exit "$code"
