#!/usr/bin/env bash
# `make docker-test`: the compose stack end to end, offline. Exit 0 only if every check held.
#
#  1. a Docker engine and a base image: the engine already there (and GLMAV_BASE_IMAGE, or
#     python:3.12-slim if present), else ../shared/ci/docker-engine.sh (GLMAV_DOCKER_ENGINE);
#  2. docker/build.sh: wheels on the host, offline image build;
#  3. docker-compose up -d with scenario ground at speed 1, on a free vehicle index i (ports
#     4560+i, 14540+i, 14550+i, 14580+i, 18570+i) that no other test uses (see INDICES);
#  4. waits until sitl, autopilot and logger are healthy;
#  5. flies docker/mission.csv from the host (glmav-gcs fly) on udp 14540+i;
#  6. checks the logger's .tlog in the volume (docker/check_tlog.py);
#  7. kills the autopilot's process (a crash, not `docker stop`), sees compose restart it
#     (RestartCount, healthy again, the simulator reports the link lost and back), arms and
#     disarms the restarted autopilot, and checks the .tlog for the gap and new heartbeats;
#  8. takes off to 3 m and kills the simulator's process mid-flight: the autopilot reports the
#     sim link lost (STATUSTEXT within 1.5 s) and keeps its HEARTBEAT, compose restarts the
#     simulator and the autopilot reports the link restored; then docker-compose down -v (also
#     on any exit, by trap) and checks nothing is left;
#  9. the bridge-network variant (compose.bridge.yaml): healthy, telemetry reaches the host via
#     host.docker.internal, and the published scripts port answers (arm/disarm both ways);
# 10. the fleet service: GLMAV_VEHICLES=2 in one container (glmav-stack): healthy, a HEARTBEAT
#     from each sysid, one .tlog holding both;
# 11. the gun launch through compose;
# 12. lockstep: scenario2 flown quietly and with the autopilot's and the simulator's containers
#     paused (docker pause) mid-flight: the same truth log bit for bit, the pauses reported.
# Progress lines "docker-test: ..."; a PASS/FAIL summary at the end.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
T0=$(date +%s.%N)
say() { echo "docker-test: $*"; }
secs() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}'; }
results=()
cur=""
check() {  # check NAME COMMAND...: run, record PASS/FAIL
  # in the background + wait, so that INT/TERM end the test at once (bash defers a trap until
  # a foreground child exits, and ignores SIGINT when the child survives it)
  local name=$1 rc; shift
  "$@" & cur=$!
  wait "$cur"; rc=$?; cur=""
  if ((rc == 0)); then results+=("PASS $name"); say "PASS $name"; return 0; fi
  results+=("FAIL $name"); say "FAIL $name"; return 1
}
kill_tree() {  # kill_tree PID: the process and its descendants (our own children only)
  local c
  for c in $(ps --ppid "$1" -o pid= 2>/dev/null); do kill_tree "$c"; done
  kill "$1" 2>/dev/null
}
summary() {
  echo "docker-test: ---- summary ($(secs "$T0") s wall) ----"
  local bad=0 r
  for r in "${results[@]}"; do echo "docker-test:   $r"; [[ $r == FAIL* ]] && bad=1; done
  if ((bad)) || ((${#results[@]} == 0)); then echo "docker-test: FAIL"; return 1; fi
  echo "docker-test: PASS"
}
die() { results+=("FAIL $1"); say "FAIL $1"; exit 1; }

project=""
cfile=$here/compose.yaml
compose() { docker-compose -p "$project" -f "$cfile" "$@"; }
work=$(mktemp -d)
down() {  # down: tear the current project down (-v) and check nothing of it is left
  local left vols
  compose down -v --remove-orphans >/dev/null 2>&1
  left=$(docker ps -aq --filter "label=com.docker.compose.project=$project" | wc -l)
  vols=$(docker volume ls -q --filter "name=${project}_runs" | wc -l)
  ((left == 0 && vols == 0)) && return 0
  say "$project: $left containers, $vols volumes left"
  return 1
}
teardown() {
  local rc=$?
  if [ -n "$cur" ]; then kill_tree "$cur"; wait "$cur" 2>/dev/null; rc=1; fi
  if [ -n "${project:-}" ]; then
    if ((rc != 0)); then compose logs --no-color --tail 30 >"$work/compose.log" 2>&1 \
      && say "last service logs: $work/compose.log"; fi
    if down; then results+=("PASS $(basename "$cfile"): torn down (down -v)")
    else results+=("FAIL $(basename "$cfile"): torn down"); rc=1; fi
  fi
  summary || rc=1
  if ((rc == 0)); then rm -rf "$work"; fi
  exit "$rc"
}
trap teardown EXIT
trap 'say "interrupted"; results+=("FAIL interrupted"); exit 1' INT TERM

# --- 1. engine and base image ----------------------------------------------------------------
# a base image already here: GLMAV_BASE_IMAGE, else the users' default, else the tag that
# ../shared/ci/docker-engine.sh builds (so a checkout elsewhere reuses what it built)
base=
if docker info >/dev/null 2>&1 && command -v docker-compose >/dev/null; then
  for tag in ${GLMAV_BASE_IMAGE:-python:3.12-slim glmav-base:bookworm}; do
    if docker image inspect "$tag" >/dev/null 2>&1; then base=$tag; break; fi
  done
fi
if [ -z "$base" ]; then
  # A machine restored from a snapshot keeps dockerd's pid file while no dockerd runs; once the
  # pid is reused (by a kernel thread, say) dockerd refuses to start ("pid file found"). A pid
  # file whose process is not a dockerd is stale: remove it so that the engine can start.
  pidf=/var/run/docker.pid
  if ! docker info >/dev/null 2>&1 && [ -f "$pidf" ]; then
    old=$(tr -cd '0-9' <"$pidf")
    if [ -z "$old" ] || [ "$(ps -p "$old" -o comm= 2>/dev/null)" != dockerd ]; then
      say "removing a stale $pidf (pid ${old:-none} is not a dockerd)"
      rm -f "$pidf" || die "docker engine (cannot remove the stale $pidf)"
    fi
  fi
  engine=${GLMAV_DOCKER_ENGINE:-$root/../shared/ci/docker-engine.sh}
  [ -f "$engine" ] || { say "no Docker engine and no $engine"; die "docker engine"; }
  say "getting an engine and a base image with $engine ..."
  base=$(bash "$engine" | tail -n 1) || die "docker engine ($engine failed)"
fi
command -v docker-compose >/dev/null || die "docker-compose not installed"
say "engine $(docker version -f '{{.Server.Version}}'), $(docker-compose version --short)," \
    "base image $base"

# --- 2. build ---------------------------------------------------------------------------------
t=$(date +%s.%N)
export GLMAV_IMAGE=${GLMAV_IMAGE:-glmav-sitl:test}
check "image built offline" bash "$here/build.sh" --base-image "$base" --image "$GLMAV_IMAGE" \
  --python "$py" || exit 1
build_s=$(secs "$t")
# the numba kernels were compiled at build time, into a cache the service user can read
check "compiled kernels cached in the image" docker run --rm --entrypoint sh "$GLMAV_IMAGE" -c \
  'test -n "$(ls "$NUMBA_CACHE_DIR"/*/*.nbi 2>/dev/null)" && test -w "$NUMBA_CACHE_DIR"'

# --- 3. up ------------------------------------------------------------------------------------
# Indices whose five ports no other test of this repository uses (defaults with up to 16
# vehicles, tests/e2e_vehicle.py 100..140, tests/processes/test_zenoh_flight.py 150..250), then 200..254.
INDICES="26 27 28 29 56 57 58 59 $(seq -s ' ' 200 254)"
pick_index() {  # the first index whose ports are free right now (bound on any address)
  "$py" - $INDICES <<'PY'
import socket
import sys
def free(kind, port):
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True
for k in map(int, sys.argv[1:]):
    if free(socket.SOCK_STREAM, 4560 + k) and all(
            free(socket.SOCK_DGRAM, p + k) for p in (14540, 14550, 14580, 18570)):
        print(k)
        break
PY
}
k=$(pick_index)
[ -n "$k" ] || die "no free vehicle index"
project=glmav-test-$k
sysid=$((k + 1))
tlog=flight-$k.tlog
export GLMAV_SCENARIO=ground GLMAV_SPEED=1 GLMAV_INSTANCE=$k GLMAV_PRESET=${GLMAV_PRESET:-robust}
unset GLMAV_RUNS  # the named volume
say "vehicle index $k (sysid $sysid): sim tcp $((4560 + k)), logger udp $((14550 + k)), " \
    "scripts udp $((14540 + k)); compose project $project"
check "compose up" compose up -d --no-build || exit 1

# --- 4. healthy -------------------------------------------------------------------------------
cid() { compose ps -q "$1"; }
status() { docker inspect -f '{{.State.Status}}/{{.State.Health.Status}}' "$(cid "$1")"; }
# How long a service may take to report healthy after it starts: a slow or loaded machine
# took 40-87 s to start a vehicle's processes here, 133 s beside make test (60 s was too short)
up_s=180
wait_healthy() {  # wait_healthy SECONDS SERVICE...
  local end=$(($(date +%s) + $1)) s; shift
  while (($(date +%s) < end)); do
    local ok=1
    for s in "$@"; do [ "$(status "$s")" = running/healthy ] || ok=0; done
    ((ok)) && return 0
    sleep 0.5
  done
  for s in "$@"; do say "  $s: $(status "$s")"; done
  return 1
}
t=$(date +%s.%N)
check "sitl, autopilot, logger healthy" wait_healthy "$up_s" sitl autopilot logger || exit 1
say "healthy $(secs "$t") s after up"

# --- 5. fly -----------------------------------------------------------------------------------
gcs=$(dirname "$py")/glmav-gcs
link=udpin:127.0.0.1:$((14540 + k))
t=$(date +%s.%N)
check "mission flown from the host" \
  timeout --foreground 200 "$gcs" fly "$here/mission.csv" --connect "$link" || exit 1
say "mission flown in $(secs "$t") s"

# --- 6. tlog ----------------------------------------------------------------------------------
tlog_ok() {  # tlog_ok [--kill-us T]: copy the logger's file out of the volume and check it
  docker cp "$(cid logger):/runs/$tlog" "$work/$tlog" \
    && "$py" "$here/check_tlog.py" "$work/$tlog" --sysid "$sysid" --items 3 --min-alt 4 "$@"
}
check "tlog in the volume: heartbeats, positions, MISSION_ITEM_REACHED" tlog_ok || exit 1

# --- 7. crash the autopilot -------------------------------------------------------------------
ap=$(cid autopilot)
init_pid=$(docker inspect -f '{{.State.Pid}}' "$ap")
child=$(ps --ppid "$init_pid" -o pid= | tr -d ' ')  # under `init: true` PID 1 is docker-init
[ -n "$child" ] || die "autopilot process not found"
kill_us=$(date +%s%6N)
kill -KILL "$child"
say "killed glmav-autopilot (host pid $child) in $ap"
restarted() {
  local end=$(($(date +%s) + 60))
  while (($(date +%s) < end)); do
    [ "$(docker inspect -f '{{.RestartCount}}' "$ap")" -ge 1 ] && wait_healthy "$up_s" autopilot \
      && return 0
    sleep 0.5
  done
  return 1
}
t=$(date +%s.%N)
check "compose restarted the autopilot (on-failure)" restarted || exit 1
say "restart count $(docker inspect -f '{{.RestartCount}}' "$ap"), healthy again after" \
    "$(secs "$t") s"
sim_reported() {
  local log
  log=$(docker logs "$(cid sitl)" 2>&1)
  grep -q "autopilot link lost" <<<"$log" \
    && [ "$(grep -c "autopilot connected" <<<"$log")" -ge 2 ]
}
check "simulator reported the link lost and the autopilot back" sim_reported
check "restarted autopilot arms and disarms" \
  timeout --foreground 60 "$py" "$here/arm_check.py" --connect "$link"
sleep 1
check "tlog: telemetry gap at the kill, heartbeats after the restart" tlog_ok --kill-us "$kill_us"

# --- 8. crash the simulator mid-flight ---------------------------------------------------------
# Airborne at 3 m, the sitl process is killed: the autopilot must tell the ground station at once
# (STATUSTEXT) and keep its HEARTBEAT going, compose restarts the simulator, the autopilot
# reconnects and says so (a restarted world starts on the ground: the vehicle ends disarmed).
gcs=$(dirname "$py")/glmav-gcs
check "airborne for the simulator crash (arm, takeoff 3 m)" \
  timeout --foreground 90 sh -c "'$gcs' arm --connect '$link' && '$gcs' takeoff 3 --connect '$link'"
sim_crash() {
  timeout --foreground 90 "$py" - "$link" "$(cid sitl)" <<'PY'
import subprocess, sys, time
from pymavlink import mavutil
link, container = sys.argv[1], sys.argv[2]
m = mavutil.mavlink_connection(link, source_system=255)
if m.wait_heartbeat(timeout=10) is None:
    sys.exit("no heartbeat before the crash")
init = subprocess.run(["docker", "inspect", "-f", "{{.State.Pid}}", container],
                      capture_output=True, text=True).stdout.strip()
child = subprocess.run(["ps", "--ppid", init, "-o", "pid="], capture_output=True,
                       text=True).stdout.split()
subprocess.run(["kill", "-KILL", *child], check=True)
t0, lost, restored, beats = time.monotonic(), None, None, 0
while time.monotonic() - t0 < 60 and restored is None:
    msg = m.recv_match(type=["STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=1)
    if msg is None:
        continue
    if msg.get_type() == "HEARTBEAT":
        beats += lost is not None and restored is None
    elif "lost" in msg.text.lower() and lost is None:
        lost = time.monotonic() - t0
    elif "restored" in msg.text.lower() and lost is not None:
        restored = time.monotonic() - t0
print(f"sim killed: 'lost' after {lost} s, 'restored' after {restored} s, "
      f"{beats} heartbeats between")
sys.exit(0 if lost is not None and lost < 1.5 and restored is not None and beats >= 1 else 1)
PY
}
check "simulator killed mid-flight: link lost reported within 1.5 s, heartbeats, link restored" \
  sim_crash
check "compose restarted the simulator (on-failure)" \
  test "$(docker inspect -f '{{.RestartCount}}' "$(cid sitl)")" -ge 1
check "compose.yaml: torn down (down -v)" down
project=""

# --- 9. the bridge-network variant (Docker Desktop layout): a smoke test ---------------------
# The sim link stays inside the shared namespace, the scripts socket 14580 + i is published,
# telemetry goes to host.docker.internal (host-gateway here).
k=$(pick_index)  # again: ports are taken and freed by other tests meanwhile
[ -n "$k" ] || die "no free vehicle index"
project=glmav-test-bridge-$k
cfile=$here/compose.bridge.yaml
export GLMAV_INSTANCE=$k GLMAV_PORT_GCS=$((18570 + k)) GLMAV_PORT_API=$((14580 + k))
check "compose.bridge.yaml up" compose up -d --no-build || exit 1
check "bridge: sitl, autopilot healthy" wait_healthy "$up_s" sitl autopilot || exit 1
check "bridge: telemetry to host.docker.internal, arm and disarm" \
  timeout --foreground 60 "$py" "$here/arm_check.py" \
  --connect "udpin:0.0.0.0:$((14540 + k))"
check "bridge: arm and disarm through the published udp $((14580 + k))" \
  timeout --foreground 60 "$py" "$here/arm_check.py" \
  --connect "udpout:127.0.0.1:$((14580 + k))"
check "compose.bridge.yaml: torn down (down -v)" down
project=""

# --- 10. the fleet service: GLMAV_VEHICLES vehicles in one container (glmav-stack) -----------
# Instances 0..N-1 (glmav-stack's numbering): sysids 1 and 2, scripts udp 14540 and 14541.
fleet_ports_free() {
  "$py" -c '
import socket, sys
for k in (0, 1):
    for kind, base in ((socket.SOCK_STREAM, 4560), *((socket.SOCK_DGRAM, b)
                       for b in (14540, 14550, 14580, 18570))):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("0.0.0.0", base + k))
            except OSError:
                sys.exit(f"port {base + k} is taken")
'
}
fleet_heartbeats() {  # a HEARTBEAT from sysid 1 + k on the scripts port 14540 + k, k = 0, 1
  timeout --foreground 70 "$py" -c '
import sys
from pymavlink import mavutil
for k in (0, 1):
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + k}", source_system=255)
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
    if hb is None or hb.get_srcSystem() != 1 + k:
        sys.exit(f"udp {14540 + k}: no HEARTBEAT from sysid {1 + k}")
    print(f"sysid {1 + k} on udp {14540 + k}: HEARTBEAT type {hb.type}")
'
}
fleet_tlog() {  # the fleet's one logger recorded both sysids
  docker exec "$(cid fleet)" python3 -c '
import glob, sys
from gcs_tools.logs.tlog import read_tlog
path = sorted(glob.glob("/runs/fleet-*/flight.tlog"))[-1]
ids = {r.sysid for r in read_tlog(path)[0]}
print(path, "sysids", sorted(ids))
sys.exit(0 if {1, 2} <= ids else 1)
'
}
project=glmav-test-fleet
cfile=$here/compose.yaml
export COMPOSE_PROFILES=fleet GLMAV_VEHICLES=2 GLMAV_INSTANCE=0
check "fleet: ports of vehicles 0 and 1 free" fleet_ports_free || exit 1
check "fleet up (GLMAV_VEHICLES=2, one container)" compose up -d --no-build fleet || exit 1
check "fleet: healthy (every sitl, autopilot and the logger)" wait_healthy "$up_s" fleet || exit 1
check "fleet: HEARTBEATs from sysids 1 and 2" fleet_heartbeats
sleep 2
check "fleet: one .tlog with both sysids in the volume" fleet_tlog

# --- 11. the gun launch through compose (GLMAV_SCENARIO=launch) ------------------------------
# The fleet goes down first; sitl, autopilot and logger come up on the launch scenario at real
# time; a client on the scripts port sees the phases' STATUSTEXTs in order, then HOLD.
launch_phases() {
  timeout --foreground 90 "$py" -c '
import sys, time
from pymavlink import mavutil
from glmav.px4_modes import name_of_custom
k, sysid = int(sys.argv[1]), int(sys.argv[2])
m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + k}", source_system=255)
want = ["Launch detected", "Apogee", "Deploy commanded", "Recovered"]
seen, end = [], time.monotonic() + 80
while time.monotonic() < end:
    msg = m.recv_match(type=["STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=1)
    if msg is None or msg.get_srcSystem() != sysid:
        continue
    if msg.get_type() == "STATUSTEXT":
        hit = [w for w in want if msg.text.startswith(w)]
        if hit:
            seen.append(hit[0])
            print("STATUSTEXT", msg.text)
    elif seen == want and name_of_custom(msg.custom_mode) == "HOLD":
        print("HEARTBEAT mode HOLD after the recovery")
        sys.exit(0)
sys.exit(f"phases seen {seen}, want {want} then HOLD")
' "$k" "$((k + 1))"
}
check "fleet: torn down (down -v)" down || exit 1
unset COMPOSE_PROFILES GLMAV_VEHICLES
k=$(pick_index)  # again: the fleet held 0 and 1, other tests take and free ports meanwhile
[ -n "$k" ] || die "no free vehicle index"
project=glmav-test-launch-$k
export GLMAV_SCENARIO=launch GLMAV_SPEED=1 GLMAV_INSTANCE=$k
check "launch: compose up (GLMAV_SCENARIO=launch)" compose up -d --no-build sitl autopilot logger \
  || exit 1
t=$(date +%s.%N)
check "launch: phases in order (launch, apogee, deploy, recovered), then HOLD" launch_phases
say "launch to HOLD seen $(secs "$t") s after up"

# --- 12. lockstep through compose: a paused container changes nothing ------------------------
# scenario2 for 8 simulated s at real-time pace, flown twice: quietly, then with the autopilot's
# and the simulator's containers each paused (docker pause: the cgroup freezer) for 2 s mid-flight.
# The ground truth must be the same bit for bit; each pause is waited out and reported as a
# stall by the other side ("sim link stalled N s"), never a failsafe.
det_flight() {  # det_flight NAME [pause]: fly, copy the truth out to $work/NAME.npy
  local name=$1 pause=${2:-} end sim
  cat >"$work/lockstep.yaml" <<YAML
services:
  sitl:
    command: ["sitl", "--duration", "8", "--truth-log", "/tmp/truth.npy"]
    restart: "no"
  autopilot:
    command: ["autopilot", "--once", "--no-gcs"]
    restart: "no"
YAML
  docker-compose -p "$project" -f "$cfile" -f "$work/lockstep.yaml" up -d --no-build sitl autopilot \
    || return 1
  sim=$(cid sitl)
  end=$(($(date +%s) + 90))
  until docker logs "$sim" 2>&1 | grep -q "lockstep on"; do
    (($(date +%s) < end)) || { say "$name: no lockstep"; return 1; }
    sleep 0.2
  done
  if [ -n "$pause" ]; then
    sleep 1; docker pause "$(cid autopilot)" >/dev/null; sleep 2
    docker unpause "$(cid autopilot)" >/dev/null
    sleep 1; docker pause "$sim" >/dev/null; sleep 2; docker unpause "$sim" >/dev/null
  fi
  [ "$(timeout 120 docker wait "$sim")" = 0 ] || { say "$name: simulator failed"; return 1; }
  timeout 30 docker wait "$(cid autopilot)" >/dev/null
  docker cp "$sim:/tmp/truth.npy" "$work/$name.npy" || return 1
  docker logs "$sim" >"$work/$name-sitl.log" 2>&1
  docker logs "$(cid autopilot)" >"$work/$name-autopilot.log" 2>&1
  compose down -v >/dev/null 2>&1
}
same_truth() {
  "$py" - "$work/quiet.npy" "$work/paused.npy" <<'PY'
import sys
import numpy as np
a, b = np.load(sys.argv[1]), np.load(sys.argv[2])
bad = [k for k in a.dtype.names if not np.array_equal(a[k], b[k])]
print(f"{len(a)} and {len(b)} truth rows; fields that differ: {bad or 'none'}")
sys.exit(1 if bad or len(a) != 8001 else 0)
PY
}
stalls_reported() {
  grep -q "sim link stalled [0-9.]* s" "$work/paused-sitl.log" \
    && grep -q "sim link stalled [0-9.]* s" "$work/paused-autopilot.log" \
    && ! grep -q "not lockstep" "$work/paused-autopilot.log" \
    && ! grep -q "sim link stalled" "$work/quiet-sitl.log"
}
check "launch: torn down (down -v)" down || exit 1
k=$(pick_index)
[ -n "$k" ] || die "no free vehicle index"
project=glmav-test-lockstep-$k
export GLMAV_SCENARIO=scenario2 GLMAV_SPEED=1 GLMAV_INSTANCE=$k
check "lockstep: scenario2 flown quietly" det_flight quiet || exit 1
check "lockstep: flown again, autopilot and simulator containers paused 2 s each" \
  det_flight paused pause || exit 1
check "lockstep: the paused flight's truth equals the quiet one's bit for bit" same_truth
check "lockstep: each pause reported as a stall by the other side, no failsafe" stalls_reported
say "build $build_s s; up to here $(secs "$T0") s"
# --- teardown: the EXIT trap (down -v, nothing left, summary) --------------------------------
