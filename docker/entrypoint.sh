#!/bin/sh
# The image's entry point: one image, one service per container, chosen by the first argument.
#   sitl | autopilot | logger | router [EXTRA ARGS...]   -> the glmav process, built from env
#   fleet [EXTRA ARGS...]     -> glmav-stack up: GLMAV_VEHICLES pairs + one logger, one container
#   anything else                                        -> run as is (e.g. glmav-gcs plan F)
# Environment (see docs/docker.md):
#   GLMAV_SCENARIO (ground)  GLMAV_PRESET (robust)  GLMAV_SPEED (1 = real time, 0 = max)
#   GLMAV_INSTANCE (0): vehicle index i -> sim tcp 4560+i, udp 14550+i / 14540+i, sysid 1+i
#   GLMAV_SIM_HOST (127.0.0.1): where the autopilot finds the simulator; GLMAV_SIM_BIND
#     (127.0.0.1): the simulator's listening address; GLMAV_LOG_BIND (127.0.0.1): the logger's
#   GLMAV_GCS_REMOTE (127.0.0.1): where the autopilot sends telemetry (host.docker.internal
#     on Docker Desktop); GLMAV_GCS_HOST (127.0.0.1): the address its GCS sockets bind
#   GLMAV_TLOG (flight.tlog for instance 0, flight-<i>.tlog otherwise): the logger's file in /runs
#   GLMAV_ROUTER_LISTEN (tcp/127.0.0.1:7447): the zenoh router's endpoint
#   GLMAV_HOME (unset: the scenario's): LAT,LON,ALT_M, the home of sitl, autopilot and fleet
#     (glmav-sitl --home), e.g. the plannedHomePosition of a plan to fly where it was drawn
#   GLMAV_VEHICLES (1): fleet: the number of vehicles (instances 0..N-1, sysids 1..N), logged
#     together in /runs/fleet-<time>/flight.tlog; no truth-<i>.npy unless `fleet --truth-log`
set -eu
i=${GLMAV_INSTANCE:-0}
case "$i" in ''|*[!0-9]*) echo "entrypoint: GLMAV_INSTANCE must be an integer, got '$i'" >&2; exit 2;; esac
role=${1:-}
[ $# -gt 0 ] && shift
case "$role" in
  sitl)
    exec glmav-sitl --scenario "${GLMAV_SCENARIO:-ground}" ${GLMAV_HOME:+--home "$GLMAV_HOME"} \
      --speed "${GLMAV_SPEED:-1}" \
      --instance "$i" --host "${GLMAV_SIM_BIND:-127.0.0.1}" "$@" ;;
  autopilot)
    exec glmav-autopilot --scenario "${GLMAV_SCENARIO:-ground}" ${GLMAV_HOME:+--home "$GLMAV_HOME"} \
      --preset "${GLMAV_PRESET:-robust}" \
      --instance "$i" --sim-host "${GLMAV_SIM_HOST:-127.0.0.1}" \
      --gcs-host "${GLMAV_GCS_HOST:-127.0.0.1}" --gcs-remote "${GLMAV_GCS_REMOTE:-127.0.0.1}" "$@" ;;
  logger)
    if [ "$i" = 0 ]; then def=flight.tlog; else def="flight-$i.tlog"; fi
    out="/runs/${GLMAV_TLOG:-$def}"
    if [ -e "$out" ]; then  # a restart or a second run: keep the old log, start a new one
      old="${out%.tlog}-$(date -u +%Y%m%dT%H%M%SZ).tlog"
      mv "$out" "$old" && echo "entrypoint: kept the previous log as $old" >&2
    fi
    exec glmav-gcs log --connect "udpin:${GLMAV_LOG_BIND:-127.0.0.1}:$((14550 + i))" \
      --out "$out" "$@" ;;
  fleet)
    case "${GLMAV_VEHICLES:-1}" in ''|*[!0-9]*|0)
      echo "entrypoint: GLMAV_VEHICLES must be a positive integer, got '${GLMAV_VEHICLES:-}'" >&2
      exit 2;; esac
    exec glmav-stack up --scenario "${GLMAV_SCENARIO:-ground}" ${GLMAV_HOME:+--home "$GLMAV_HOME"} \
      --preset "${GLMAV_PRESET:-robust}" \
      --speed "${GLMAV_SPEED:-1}" --vehicles "${GLMAV_VEHICLES:-1}" \
      --run-dir "/runs/fleet-$(date -u +%Y%m%dT%H%M%SZ)" "$@" ;;
  router)
    exec glmav-router --listen "${GLMAV_ROUTER_LISTEN:-tcp/127.0.0.1:7447}" "$@" ;;
  '')
    echo "entrypoint: give a service: sitl, autopilot, logger, router or fleet" >&2; exit 2 ;;
  *)
    exec "$role" "$@" ;;
esac
