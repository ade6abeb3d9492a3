# Bridge-network variant for Docker Desktop (macOS, Windows), where host networking does not
# reach the host's loopback. See docs/docker.md.
#
#   docker-compose -f docker/compose.bridge.yaml up -d
#
# sitl, autopilot and logger share one network namespace (the sitl container's): the sim link
# (TCP 4560 + i) stays inside on its loopback, unpublished. The autopilot sends telemetry to
# the host (GLMAV_GCS_REMOTE, default host.docker.internal) on UDP 14550 + i (QGroundControl)
# and 14540 + i (scripts, MAVSDK), as PX4 SITL does; those are the host's listening ports, so
# they are not published (a published 14550 would take the port QGC listens on). Answers come
# back on the same UDP flows. The autopilot's own sockets, UDP 18570 + i (ground stations) and
# 14580 + i (scripts) are published, so a tool on the host can also open the link itself
# (e.g. pymavlink udpout:localhost:14580, QGC: a UDP link to localhost:18570).
#
# The logger (profile `logger`) only hears the vehicle when telemetry stays inside:
#   GLMAV_GCS_REMOTE=127.0.0.1 docker-compose -f docker/compose.bridge.yaml --profile logger up -d
# then it records the ground-station link (14550 + i inside) into the volume, and host scripts
# talk to the published 14580 + i (the scripts link is separate, so the logger keeps its feed).
#
# Environment: as compose.yaml; GLMAV_INSTANCE must match the published ports below (0 -> the
# defaults), so for vehicle i also set GLMAV_PORT_GCS=18570+i and GLMAV_PORT_API=14580+i.
version: "3.8"

x-glmav: &glmav
  image: ${GLMAV_IMAGE:-glmav-sitl:latest}
  init: true
  environment: &env
    GLMAV_SCENARIO: ${GLMAV_SCENARIO:-ground}
    GLMAV_PRESET: ${GLMAV_PRESET:-robust}
    GLMAV_SPEED: ${GLMAV_SPEED:-1}
    GLMAV_INSTANCE: ${GLMAV_INSTANCE:-0}
    GLMAV_GCS_REMOTE: ${GLMAV_GCS_REMOTE:-host.docker.internal}
    GLMAV_GCS_HOST: 0.0.0.0
  healthcheck:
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
    # Docker Desktop resolves host.docker.internal itself; this makes Linux engines do the same
    # (the other services share this container's network, /etc/hosts included).
    extra_hosts:
      - "host.docker.internal:host-gateway"
    ports:
      - "${GLMAV_PORT_GCS:-18570}:${GLMAV_PORT_GCS:-18570}/udp"
      - "${GLMAV_PORT_API:-14580}:${GLMAV_PORT_API:-14580}/udp"

  autopilot:
    <<: *glmav
    command: ["autopilot"]
    restart: on-failure
    network_mode: "service:sitl"
    depends_on: [sitl]

  logger:
    <<: *glmav
    command: ["logger"]
    restart: on-failure
    network_mode: "service:sitl"
    depends_on: [sitl]
    profiles: ["logger"]
    volumes:
      - ${GLMAV_RUNS:-runs}:/runs

volumes:
  runs:
