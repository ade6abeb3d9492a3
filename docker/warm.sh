#!/bin/sh
# Compile the numba kernels the processes load into the cache (NUMBA_CACHE_DIR, else beside the
# sources), so that a process started afterwards loads them instead of compiling them (~5-20 s
# a process here, minutes on a slow machine): the model step, controller, trajectory and
# sim-link codec by a short in-process flight, the ground-station telemetry's, the simulator's
# fused lockstep step and the autopilot's lockstep loop by loading them. On a warm cache it only
# loads them (a few seconds). The image build runs it, and so does the test suite before its
# first test that starts a process.
#   [PYTHON=python3] docker/warm.sh
set -eu
PY=${PYTHON:-python3}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$PY" -m experiments.paper scenario2 --wire --duration 1 --out "$out" >/dev/null
"$PY" -c "from autopilot.mavlink import telemetry_kernel as t; t.load()"
"$PY" -c "from sitl import lockstep; lockstep.load_kernel()"
"$PY" -c "from autopilot import lockstep_loop; lockstep_loop.load()"
