#!/usr/bin/env bash
# Compose-level test: runs the demo and checks, from the trace, consensus
# and a bounded tracking error; kills a player container mid-run and checks
# the coordinator reports it clearly and exits non-zero; kills and restarts
# one under --on-player-loss=continue and checks it rejoins; cuts one off
# the network and puts it back and checks the run recovers; runs three
# sites linked by routers (the trace equal to sim's), cuts one site off,
# and runs an aggregative game of 3,000 players over the same three sites
# (its trace equal to sim's).
#
# `deploy/test.sh sites` runs only steps 5, 6 and 7 (three sites);
# `deploy/test.sh partition` only step 4.
#
# Every step starts from nothing (whatever a crashed earlier run left of
# its compose project is removed first) and removes its containers and
# network when it ends, passed or failed; the script checks at its end
# that none is left. A failing step prints the logs of its coordinator,
# players, routers and watcher.
set -uo pipefail
cd "$(dirname "$0")"
only="${1:-all}"
case "$only" in all | sites | partition) ;; *) echo "usage: deploy/test.sh [all|sites|partition]"; exit 2 ;; esac
file=out-compose.yaml
project=""
used=""
# Removes a project's containers and networks by their compose label, so
# it works whatever compose file last described the project.
# Step 2's network outlived its containers in three of four runs in
# session 14 (`network rm` refused it for over 30 s after every container
# was gone; the EXIT trap's removal, minutes later, took it). So stale
# endpoints are disconnected by force, and removal is tried again, for
# up to 30 s, until nothing of the project is listed.
left_of() {
  docker ps -a --filter "label=com.docker.compose.project=$1" --format 'container {{.Names}} ({{.Status}})'
  docker network ls --filter "label=com.docker.compose.project=$1" --format 'network {{.Name}}'
}
remove_project() {
  for _ in $(seq 1 30); do
    docker ps -aq --filter "label=com.docker.compose.project=$1" | xargs -r docker rm -f >/dev/null 2>&1
    for n in $(docker network ls -q --filter "label=com.docker.compose.project=$1"); do
      for e in $(docker network inspect -f '{{range $k, $v := .Containers}}{{$k}} {{end}}' "$n" 2>/dev/null); do
        docker network disconnect -f "$n" "$e" >/dev/null 2>&1
      done
      docker network rm "$n" >/dev/null 2>&1
    done
    [ -n "$(left_of "$1")" ] || return 0
    sleep 1
  done
}
cleanup() { [ -z "$project" ] || remove_project "$project"; }
cleanup_all() { for p in $used; do remove_project "$p"; done; }
trap cleanup_all EXIT
# A step's project: recorded for the final cleanup, and emptied of
# anything an earlier run left (a stale router keeps the credentials of
# the run that started it).
begin() {
  project="$1"
  used="$used $project"
  remove_project "$project"
}
# Step 1's demo removes its own containers when it ends: its failures
# print what it printed instead (the coordinator's summary among it).
demo_log=""
logs() {
  if [ -n "$demo_log" ] && [ -f "$demo_log" ]; then
    echo "--- last lines of $demo_log ---"
    tail -n 60 "$demo_log" | sed 's/^/  | /'
  fi
  [ -n "$project" ] || return 0
  echo "--- last lines of every container of $project ---"
  for c in $(docker ps -aq --filter "label=com.docker.compose.project=$project"); do
    echo "--- $(docker inspect -f '{{.Name}} (exit {{.State.ExitCode}}, restarts {{.RestartCount}})' "$c")"
    docker logs --tail 40 "$c" 2>&1 | sed 's/^/  | /'
  done
}
# Every thread's stack in each of the project's processes that still run
# (gdb from the host attaches to a container's process by its host pid):
# a run that stalls shows where each process waits. Frames are cut to the
# function and its place; the full dumps stay in out-stacks/.
stacks() {
  [ -n "$project" ] && command -v gdb >/dev/null 2>&1 || return 0
  mkdir -p out-stacks
  for c in $(docker ps -q --filter "label=com.docker.compose.project=$project"); do
    name=$(docker inspect -f '{{.Name}}' "$c" | tr -d /)
    pid=$(docker inspect -f '{{.State.Pid}}' "$c")
    [ "${pid:-0}" -gt 0 ] || continue
    timeout 60 gdb -p "$pid" -batch -ex "thread apply all bt 14" > "out-stacks/$name.txt" 2>&1 || true
    echo "--- threads of $name (pid $pid; full dump: deploy/out-stacks/$name.txt)"
    grep -E '^Thread |^#' "out-stacks/$name.txt" \
      | sed -E 's/^(#[0-9]+) +0x[0-9a-f]+ in /\1 /; s/ \(.*\) at / at /; s/ \([^)]*\)$//' \
      | cut -c1-180 | sed 's/^/  | /'
  done
}
fail() { echo "deploy/test.sh: FAIL: $*"; logs; stacks; exit 1; }
bin="${NASHTRACK_BIN:-$(ls -t ../target/release/nashtrack ../target/debug/nashtrack 2>/dev/null | head -n 1)}"
[ -n "$bin" ] || { (cd .. && cargo build -p nashtrack) || exit 1; bin=../target/debug/nashtrack; }
export NASHTRACK_BIN="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
bin="$NASHTRACK_BIN"
if [ "$only" = all ]; then

# 1. The demo to completion, its watch service polled while it runs: the
# page is served and /state shows the run advancing, all five players alive.
export NASHTRACK_WATCH_PORT="${NASHTRACK_WATCH_PORT:-$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}"
rm -f out-watch.json out-watch-first.json out-page.html
(
  for _ in $(seq 1 1200); do
    s=$(curl -s --max-time 2 "http://127.0.0.1:$NASHTRACK_WATCH_PORT/state" || true)
    case "$s" in *'"phase":"running"'*)
      [ -f out-watch-first.json ] || echo "$s" > out-watch-first.json
      echo "$s" > out-watch.json
      curl -s --max-time 2 "http://127.0.0.1:$NASHTRACK_WATCH_PORT/" > out-page.html || true ;;
    esac
    sleep 0.1
  done
) &
poller=$!
demo_log=out-demo.log
./demo.sh > out-demo.log 2>&1 || { kill "$poller" 2>/dev/null; fail "demo exited non-zero"; }
kill "$poller" 2>/dev/null
[ -s out-watch.json ] || fail "the watch service never showed the run running"
python3 - out-watch-first.json out-watch.json <<'PY' || fail "the watch service's state"
import json, sys
first, last = (json.load(open(p)) for p in sys.argv[1:])
assert last["k"] > first["k"], (first["k"], last["k"])
assert len(last["players"]) == 5 and all(p["alive"] for p in last["players"]), last["players"]
assert last["tracking_error"] > 0 and last["rejected"] == 0, last
print(f"watch service: ticks {first['k']} -> {last['k']} seen in /state, 5 players alive")
PY
grep -q '<svg id="plane"' out-page.html || fail "the watch service did not serve the page"
# The coordinator may drop nothing but the second answers to a tick it
# repeated (a loaded machine can hold reports past --repeat-after); any
# other reason is a failure.
drops=$(sed -n 's/^coordinator_1 *| dropped (coordinator) //p' out-demo.log)
case "$drops" in
  0) ;;
  "") fail "the demo printed no coordinator summary (no \"dropped (coordinator)\" line)" ;;
  *) n=${drops%% *}
     [ "$drops" = "$n (repeat: $n)" ] || fail "coordinator dropped messages: $drops"
     grep -q "repeated .* tick(s) whose reports were overdue; $n report(s) came again" out-demo.log \
       || fail "coordinator dropped $n repeats without saying which ticks it repeated" ;;
esac
awk -F, -v ticks=1000 '
  NR == 2 { t0 = $3; c0 = $4 }
  NR > 1 { n++; k = $1; if (k >= ticks * 0.8) { if ($3 > mt) mt = $3; if ($4 > mc) mc = $4 } }
  END {
    if (n != ticks + 1) { print "rows: " n; exit 1 }
    printf "trace: %d rows; after the transient max tracking %.4g (initial %.4g), max consensus %.4g (initial %.4g)\n", n, mt, t0, mc, c0
    if (mt >= 0.05 * t0) { print "tracking error not bounded"; exit 1 }
    if (mc >= 0.01 * c0) { print "no consensus"; exit 1 }
  }' out/trace.csv || fail "trace check"
echo "ok: demo run tracks and reaches consensus (coordinator drops: ${drops:-none printed})"
demo_log=""

# 2. A player container killed mid-run.
begin nashtrack-fault
NASHTRACK_SETTINGS="--eps=0.05 --tau=10 --q=20 --ticks=100000000" ./gen-compose.sh 5 > out-compose.yaml
rm -f out/trace.csv
docker-compose -p "$project" -f out-compose.yaml up -d >/dev/null 2>&1 || fail "compose up"
for _ in $(seq 1 600); do
  [ "$(stat -c %s out/trace.csv 2>/dev/null || echo 0)" -gt 8192 ] && break
  sleep 0.1
done
[ "$(stat -c %s out/trace.csv 2>/dev/null || echo 0)" -gt 8192 ] || fail "the run never started"
killed=$(date +%s.%N)
docker kill "${project}_player2_1" >/dev/null || fail "cannot kill player 2"
code=$(timeout 60 docker wait "${project}_coordinator_1") || fail "coordinator did not exit within 60 s"
took=$(echo "$(date +%s.%N) - $killed" | bc)
logs=$(docker logs "${project}_coordinator_1" 2>&1)
[ "$code" != 0 ] || fail "coordinator exited 0 after a player died"
echo "$logs" | grep -q "player 2 died" || { echo "$logs"; fail "coordinator did not name player 2"; }
rows=$(($(wc -l < out/trace.csv) - 1))
[ "$rows" -gt 10 ] || fail "trace so far has only $rows rows"
printf 'ok: killed player 2; the coordinator exited %s after %.2f s naming it (%d rows written)\n' "$code" "$took" "$rows"
cleanup


fi

# Steps 3 and 4 share: a fault-tolerant run of $1 ticks under project
# $project, started and under way (4 KB of trace written)...
start_tolerant() {
  NASHTRACK_FAULTS="--on-player-loss=continue" NASHTRACK_SETTINGS="--eps=0.05 --tau=10 --q=20 --ticks=$1" ./gen-compose.sh 5 > out-compose.yaml
  rm -f out/trace.csv
  docker-compose -p "$project" -f out-compose.yaml up -d >/dev/null 2>&1 || fail "compose up"
  for _ in $(seq 1 600); do
    [ "$(stat -c %s out/trace.csv 2>/dev/null || echo 0)" -gt 8192 ] && return 0
    sleep 0.1
  done
  fail "the run never started"
}
# ...waiting up to $1 s for the coordinator to log "player $victim lost"...
victim=2
await_loss() {
  for _ in $(seq 1 "$(($1 * 10))"); do
    docker logs "${project}_coordinator_1" 2>&1 | grep -q "player $victim lost" && return 0
    sleep 0.1
  done
  return 1
}
# ...and, after fault $1, the end of the run: exit 0, player 2 rejoined,
# the tracking error from tick $2 on under 5 % (mean) and 10 % (max) of
# the initial error. Sets $line (the rejoin) and $degraded.
# A run is waited for while it makes progress: it fails as stalled once
# its trace gains no row for 60 s, and as too slow only past 20 minutes.
# (A flat 300 s used to fail runs that were merely slow on a loaded
# machine: one was at tick 3780 of 4000, advancing 10 ticks/s, when the
# 300 s ran out.)
await_recovery() {
  local rows last_rows=-1 still=0 began=$SECONDS
  while [ "$(docker inspect -f '{{.State.Running}}' "${project}_coordinator_1" 2>/dev/null)" = true ]; do
    rows=$(wc -l < out/trace.csv 2>/dev/null || echo 0)
    if [ "$rows" = "$last_rows" ]; then still=$((still + 1)); else still=0; last_rows=$rows; fi
    [ "$still" -lt 60 ] || fail "the run with a $1 stalled: its trace gained no row for 60 s (at $rows lines)"
    [ $((SECONDS - began)) -lt 1200 ] || fail "the run with a $1 did not finish within 20 minutes (at $rows lines, still advancing)"
    sleep 1
  done
  echo "the run with a $1 ended after $((SECONDS - began)) s of waiting"
  code=$(timeout 30 docker wait "${project}_coordinator_1") || fail "the run with a $1 did not finish"
  logs=$(docker logs "${project}_coordinator_1" 2>&1)
  [ "$code" = 0 ] || fail "the run with a $1 exited $code"
  line=$(echo "$logs" | grep -E "player $victim lost at tick [0-9]+, rejoined at tick [0-9]+") || fail "player $victim did not rejoin after the $1"
  degraded=$(echo "$logs" | grep -E "^degraded ticks")
  awk -F, -v from="$2" -v what="$1" 'NR == 2 { t0 = $3 } NR > 1 && $1 >= from { n++; sum += $3; if ($3 > m) m = $3 }
    END { printf "after the %s, k >= %d: mean tracking error %.4g, max %.4g (initial %.4g)\n", what, from, sum / n, m, t0; exit !(sum / n < 0.05 * t0 && m < 0.1 * t0) }' out/trace.csv || { echo "$degraded"; fail "the error did not come back under its bound after the $1"; }
}

if [ "$only" = partition ]; then
  # Step 4 alone: the image and the credentials that step 1 makes.
  ./build-image.sh >/dev/null || fail "cannot build the image"
  # The last run's are this script's own: `secrets` takes only a new folder.
  rm -rf out/secrets
  "$bin" secrets --dir out/secrets --players 5 --host router >/dev/null || fail "cannot write the credentials"
fi

if [ "$only" = all ]; then
# 3. Crash and rejoin: with --on-player-loss=continue, player 2's container
# is killed mid-run and started again; it rejoins and the error comes back.
begin nashtrack-rejoin
start_tolerant 3000
docker kill "${project}_player2_1" >/dev/null || fail "cannot kill player 2"
await_loss 10 || true
docker start "${project}_player2_1" >/dev/null || fail "cannot restart player 2"
await_recovery restart 2400
echo "ok: $line; $degraded"
cleanup
fi

if [ "$only" = all ] || [ "$only" = partition ]; then
# 4. A partition: with --on-player-loss=continue, player 2's container is
# cut off the compose network for 8 s (docker network disconnect), then
# put back. The router and player 2 declare each other gone after the 3 s
# lease (zenoh/*.json5); player 2 leaves, compose restarts it (restart:
# on-failure), it reconnects once the network is back and rejoins.
begin nashtrack-partition
start_tolerant 4000
net="${project}_default"
cut=$(date +%s.%N)
docker network disconnect "$net" "${project}_player2_1" || fail "cannot cut player 2 off"
await_loss 20 || fail "the coordinator did not notice the partition within 20 s"
noticed=$(echo "$(date +%s.%N) - $cut" | bc)
sleep "$(echo "8 - $noticed" | bc | awk '{ print ($1 > 0) ? $1 : 0 }')"
docker network connect "$net" "${project}_player2_1" || fail "cannot reconnect player 2"
healed=$(echo "$(date +%s.%N) - $cut" | bc)
await_recovery partition 3400
# Nobody else may pay for it: with Zenoh's 10 s TCP linger (see
# .cargo/config.toml) the router stalled and healthy players lost their
# sessions too.
others=$(echo "$logs" | grep -E "player [0134] lost at tick" | tr '\n' ';')
[ -z "$others" ] || fail "players that were not cut off lost their sessions too: $others"
printf 'ok: partition noticed after %.1f s, healed after %.1f s; %s; %s\n' "$noticed" "$healed" "$line" "$degraded"
# Its router and watcher run until removed: before this line they were
# not, and the next run's step 4 met a stale router holding the previous
# run's credentials.
cleanup
fi

if [ "$only" != partition ]; then

# 5. Three sites (deploy/gen-sites.sh): a router per site, linked over a
# backbone network; players spread over the sites, two of them in one host
# process. The run completes and its trace equals the simulator's.
[ "$only" = all ] || ./build-image.sh >/dev/null || fail "cannot build the image"
begin nashtrack-sites
file=out-sites.yaml
./gen-sites.sh > "$file"
rm -f out/trace.csv
start=$(date +%s.%N)
docker-compose -p "$project" -f "$file" up --abort-on-container-exit --exit-code-from coordinator > out-sites.log 2>&1
code=$?
took=$(echo "$(date +%s.%N) - $start" | bc)
[ "$code" = 0 ] || { tail -30 out-sites.log; fail "the three-site run exited $code"; }
"$bin" sim --eps=0.05 --tau=10 --q=20 --ticks=1000 --out out/sites-sim.csv > /dev/null || fail "sim"
cmp -s out/trace.csv out/sites-sim.csv || fail "the three-site trace differs from sim's"
printf 'ok: three sites, routers linked, players 2 and 3 in one host: %.1f s, trace equals sim bit for bit\n' "$took"
cleanup

# 6. Site c's router cut off the backbone for about 6 s, with
# --on-player-loss=continue: the coordinator goes on without player 4 (it
# is the only player there), player 4 leaves when it loses the run and is
# restarted, and rejoins once the routers are linked again.
begin nashtrack-sites-cut
NASHTRACK_FAULTS="--on-player-loss=continue" NASHTRACK_SETTINGS="--eps=0.05 --tau=10 --q=20 --ticks=4000" ./gen-sites.sh > "$file"
rm -f out/trace.csv
docker-compose -p "$project" -f "$file" up -d >/dev/null 2>&1 || fail "compose up"
for _ in $(seq 1 600); do
  [ "$(stat -c %s out/trace.csv 2>/dev/null || echo 0)" -gt 8192 ] && break
  sleep 0.1
done
victim=4
cut=$(date +%s.%N)
docker network disconnect "${project}_backbone" "${project}_router-c_1" || fail "cannot cut site c's router off"
await_loss 20 || fail "the coordinator did not notice site c's loss within 20 s"
noticed=$(echo "$(date +%s.%N) - $cut" | bc)
sleep "$(echo "6 - $noticed" | bc | awk '{ print ($1 > 0) ? $1 : 0 }')"
docker network connect "${project}_backbone" "${project}_router-c_1" || fail "cannot link site c again"
healed=$(echo "$(date +%s.%N) - $cut" | bc)
await_recovery "cut of site c" 3400
others=$(echo "$logs" | grep -E "player [0-3] lost at tick" | tr '\n' ';')
[ -z "$others" ] || fail "players of the other sites lost their sessions too: $others"
printf 'ok: site c cut off, noticed after %.1f s, linked again after %.1f s; %s; %s\n' "$noticed" "$healed" "$line" "$degraded"
cleanup

# 7. An aggregative game of 3,000 players over the three sites, 1,000 per
# site in one host process each (examples/games/aggregative.toml at N =
# 3000; every process reads the same file from /out): the run completes
# and its trace equals the simulator's bit for bit. Between sites only
# the ring's boundary iterates cross the backbone.
begin nashtrack-sites-aggregative
agg_players=3000
agg_game=out/aggregative-$agg_players.toml
sed "s/^players = 1000$/players = $agg_players/" ../examples/games/aggregative.toml > "$agg_game"
grep -q "^players = $agg_players$" "$agg_game" || fail "cannot write the game of $agg_players players"
agg_settings="--eps=0.1 --alpha=0.3 --q=5 --ticks=600"
NASHTRACK_SETTINGS="$agg_settings" ./gen-sites.sh "/$agg_game" "$agg_players" > "$file"
rm -f out/trace.csv
start=$(date +%s.%N)
docker-compose -p "$project" -f "$file" up --abort-on-container-exit --exit-code-from coordinator > out-sites.log 2>&1
code=$?
took=$(echo "$(date +%s.%N) - $start" | bc)
[ "$code" = 0 ] || { tail -30 out-sites.log; fail "the aggregative three-site run exited $code"; }
# shellcheck disable=SC2086
"$bin" sim --game "$agg_game" $agg_settings --out out/sites-aggregative-sim.csv > /dev/null || fail "sim of the aggregative game"
rows=$(($(wc -l < out/trace.csv) - 1))
[ "$rows" = 601 ] || fail "the aggregative three-site trace has $rows rows, not 601"
cmp -s out/trace.csv out/sites-aggregative-sim.csv || fail "the aggregative three-site trace differs from sim's"
printf 'ok: aggregative game of %d players over three sites (a host of %d each): %.1f s, trace equals sim bit for bit\n' "$agg_players" "$((agg_players / 3))" "$took"
cleanup
fi
# Nothing may be left running: no container, no network of any step.
project=""
for p in $used; do
  remove_project "$p"
  left="$(docker ps -a --filter "label=com.docker.compose.project=$p" --format '{{.Names}} ({{.Status}})')"
  [ -z "$left" ] || fail "project $p left containers behind: $(echo $left)"
  for n in $(docker network ls --filter "label=com.docker.compose.project=$p" --format '{{.Name}}'); do
    attached=$(docker network inspect -f '{{len .Containers}}' "$n" 2>/dev/null || echo 0)
    # dockerd sometimes keeps a stale endpoint on a network none of whose
    # containers exists any more, and refuses to remove it until it is
    # restarted: nothing runs on it, so it is reported, not failed.
    [ "$attached" = 0 ] || fail "project $p left network $n behind with $attached container(s) on it"
    echo "warning: Docker refuses to remove network $n (\"has active endpoints\", with no container on it: a stale endpoint in dockerd)"
  done
done
case "$only" in
  all) echo "deploy/test.sh: 7 passed, 0 failed" ;;
  partition) echo "deploy/test.sh partition: 1 passed, 0 failed" ;;
  *) echo "deploy/test.sh $only: 3 passed, 0 failed" ;;
esac
