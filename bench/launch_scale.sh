#!/bin/bash
# The aggregative scale rows of docs/benchmarks.md ("Aggregative games
# on hosts"): `launch` of examples/games/aggregative.toml at N players
# on H hosts against `sim` of the same settings.
#
#   bench/launch_scale.sh N HOSTS TICKS [more launch and sim flags]
#
# Prints the load average before and after, ticks per second and the
# coordinator's start-up (launch's own summary), launch's wall time, the
# peak resident memory (VmHWM, sampled every 0.2 s) of the largest host
# and of the coordinator, and whether the trace equals sim's byte for
# byte. BIN picks the binary (default: the release build). LIVE=1 makes
# every cost read an input `d` (default sin(0.1 t), the example's own
# term) and passes `--inputs live` to launch alone (nobody publishes, so
# the trace is still sim's): every player a reader of live inputs, each
# sent its own copy of every tick. LAUNCH_FLAGS are passed to launch
# alone (e.g. --router).
set -u
N=$1
H=$2
T=$3
shift 3
root=$(cd "$(dirname "$0")/.." && pwd)
BIN=${BIN:-$root/target/release/nashtrack}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
game=$dir/aggregative-$N.toml
sed "s/^players = 1000$/players = $N/" "$root/examples/games/aggregative.toml" >"$game"
launch_flags=(${LAUNCH_FLAGS:-})
if [ "${LIVE:-0}" = 1 ]; then
  sed -i 's/(a + sin(0.1\*t) - s)/(a + d - s)/' "$game"
  printf '[[input]]\nname = "d"\ndefault = "sin(0.1*t)"\n' >>"$game"
  launch_flags+=(--inputs live)
fi
steps=(--eps 0.1 --alpha 0.3 --q 5 --ticks "$T")
"$BIN" sim --game "$game" "${steps[@]}" "$@" --out "$dir/sim.csv" >/dev/null 2>&1 || {
  echo "sim failed"
  exit 1
}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
start=$(date +%s.%N)
"$BIN" launch --game "$game" "${steps[@]}" --hosts "$H" "${launch_flags[@]}" "$@" --out "$dir/launch.csv" >"$dir/launch.log" 2>&1 &
launch=$!
declare -A peak role
descendants() {
  local c
  for c in $(pgrep -P "$1"); do
    echo "$c"
    descendants "$c"
  done
}
while kill -0 "$launch" 2>/dev/null; do
  for p in $(descendants "$launch"); do
    hwm=$(awk '/VmHWM/ {print $2}' "/proc/$p/status" 2>/dev/null)
    [ -n "$hwm" ] || continue
    if [ -z "${peak[$p]:-}" ] || [ "$hwm" -gt "${peak[$p]}" ]; then peak[$p]=$hwm; fi
    [ -n "${role[$p]:-}" ] || role[$p]=$(tr '\0' ' ' <"/proc/$p/cmdline" 2>/dev/null | awk '{print $2}')
  done
  sleep 0.2
done
wait "$launch"
status=$?
end=$(date +%s.%N)
echo "load average after:  $(cut -d' ' -f1-3 /proc/loadavg)"
sed 's/\x1b\[[0-9;]*m//g' "$dir/launch.log" | grep -E "wall time|ticks per second|tick latency|repeated|^dropped"
echo "launch wall time $(echo "$end - $start" | bc) s (exit $status)"
# The largest peak of a role in MB, or "not sampled" (a run shorter than
# one sample).
max() {
  local kb
  kb=$(for p in "${!peak[@]}"; do [ "${role[$p]}" = "$1" ] && echo "${peak[$p]}"; done | sort -n | tail -1)
  if [ -n "$kb" ]; then echo "$((kb / 1024)) MB"; else echo "not sampled"; fi
}
echo "peak RSS: largest host $(max host), coordinator $(max coordinator)"
if cmp -s "$dir/launch.csv" "$dir/sim.csv"; then
  echo "trace equal to sim ($(($(wc -l <"$dir/sim.csv") - 1)) rows)"
else
  echo "trace DIFFERS from sim"
  exit 1
fi
