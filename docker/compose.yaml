# GLMAV SITL stack: simulator, autopilot, logger (+ zenoh router under the `zenoh` profile).
# Host networking (Linux): every port is on the host's loopback, as PX4 recommends; for Docker
# Desktop use compose.bridge.yaml (docs/docker.md). Works with docker-compose v1 (>= 1.28) and
# `docker compose` v2.
#
#   docker/build.sh                                 # wheels + image glmav-sitl:latest
#   docker-compose -f docker/compose.yaml up -d     # vehicle 1: sim tcp 4560, udp 14550/14540
#   GLMAV_INSTANCE=1 docker-compose -p glmav1 -f docker/compose.yaml up -d   # vehicle 2 ...
#   docker-compose -f docker/compose.yaml --profile zenoh up -d               # + router
#   GLMAV_VEHICLES=3 docker-compose -f docker/compose.yaml --profile fleet up -d fleet
#                                         # 3 vehicles in one container (glmav-stack), sysids 1-3
#
# Environment (defaults in brackets): GLMAV_SCENARIO [ground], GLMAV_PRESET [robust],
# GLMAV_SPEED [1], GLMAV_INSTANCE [0] (vehicle index i: ports + i, sysid 1 + i; one compose
# project per vehicle), GLMAV_GCS_REMOTE [127.0.0.1], GLMAV_RUNS [runs: the named volume; a path
# such as ../runs bind-mounts it - the directory must be writable by uid 1000], GLMAV_IMAGE
# [glmav-sitl:latest], GLMAV_BASE_IMAGE [python:3.12-slim] (for `build`), GLMAV_VEHICLES [1]
# (the fleet service's vehicle count), GLMAV_HOME [the scenario's] (LAT,LON,ALT_M: the home
# of sitl, autopilot and fleet, e.g. a plan's plannedHomePosition).
version: "3.8"

x-glmav: &glmav
  image: ${GLMAV_IMAGE:-glmav-sitl:latest}
  network_mode: host
  init: true
  environment: &env
    GLMAV_SCENARIO: ${GLMAV_SCENARIO:-ground}
    GLMAV_PRESET: ${GLMAV_PRESET:-robust}
    GLMAV_SPEED: ${GLMAV_SPEED:-1}
    GLMAV_INSTANCE: ${GLMAV_INSTANCE:-0}
    GLMAV_GCS_REMOTE: ${GLMAV_GCS_REMOTE:-127.0.0.1}
    GLMAV_VEHICLES: ${GLMAV_VEHICLES:-1}
    GLMAV_HOME: ${GLMAV_HOME:-}
  healthcheck: &health
    test: ["CMD", "python3", "/opt/glmav/healthcheck.py"]
    interval: 2s
    timeout: 5s
    retries: 3
    start_period: 20s

services:
  sitl:
    <<: *glmav
    build:
      context: .
      args:
        BASE_IMAGE: ${GLMAV_BASE_IMAGE:-python:3.12-slim}
    command: ["sitl"]
    restart: on-failure

  autopilot:
    <<: *glmav
    command: ["autopilot"]
    restart: on-failure
    depends_on: [sitl]

  logger:
    <<: *glmav
    command: ["logger"]
    restart: on-failure
    volumes:
      - ${GLMAV_RUNS:-runs}:/runs

  router:
    <<: *glmav
    command: ["router"]
    restart: on-failure
    profiles: ["zenoh"]

  # GLMAV_VEHICLES sitl+autopilot pairs and one logger, supervised by glmav-stack in one
  # container (it stops them all if one dies; compose then restarts the container). No ground
  # truth log (glmav-stack's default): a fleet runs for days at speed 1 and the truth would add
  # 634 MB per simulated hour at 1 kHz per vehicle to the volume; command ["fleet",
  # "--truth-log"] adds it
  fleet:
    <<: *glmav
    command: ["fleet"]
    restart: on-failure
    profiles: ["fleet"]
    volumes:
      - ${GLMAV_RUNS:-runs}:/runs

volumes:
  runs:
