# One image for every GLMAV service (sitl, autopilot, logger, router): see docs/docker.md.
# The build is offline: the project and its dependencies come as wheels in the build context
# (docker/wheels/deps and docker/wheels/project, filled by docker/build.sh on the host).
#   docker/build.sh [--base-image TAG]
ARG BASE_IMAGE=python:3.12-slim

# Stage 1: the dependencies in a venv (the wheels stay in this stage, not in the image).
FROM ${BASE_IMAGE} AS deps
COPY wheels/deps/ /tmp/wheels/deps/
RUN python3 -m venv /opt/glmav \
 && /opt/glmav/bin/pip install --no-cache-dir --no-index --find-links /tmp/wheels/deps \
      /tmp/wheels/deps/*.whl

# Stage 2: the image; the project's wheel is the only layer a code change rebuilds.
FROM ${BASE_IMAGE}
ENV LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/glmav \
    PATH=/opt/glmav/bin:$PATH \
    MPLBACKEND=Agg \
    NUMBA_CACHE_DIR=/opt/glmav/numba-cache
COPY --from=deps /opt/glmav /opt/glmav
COPY wheels/project/ /tmp/wheels/project/
RUN /opt/glmav/bin/pip install --no-cache-dir --no-index --no-deps /tmp/wheels/project/*.whl \
 && rm -rf /tmp/wheels \
 && glmav-sitl --help >/dev/null && glmav-autopilot --help >/dev/null

COPY entrypoint.sh healthcheck.py warm.sh /opt/glmav/
RUN chmod 0755 /opt/glmav/entrypoint.sh && chmod 0644 /opt/glmav/healthcheck.py \
 && useradd --uid 1000 --user-group --create-home --shell /usr/sbin/nologin glmav \
 && mkdir -p /runs && chown glmav:glmav /runs
# The compiled kernels (numba) are built here (warm.sh says which), so a container starts
# without compiling them (~5-20 s).
RUN sh /opt/glmav/warm.sh && chown -R glmav:glmav /opt/glmav/numba-cache
USER glmav
# /runs: where the logger writes (compose mounts a volume there; no VOLUME here, so the other
# services get no anonymous volumes)
WORKDIR /runs

# Passive: finds the service among the container's processes and checks its sockets.
HEALTHCHECK --interval=5s --timeout=5s --start-period=20s --retries=3 \
  CMD ["python3", "/opt/glmav/healthcheck.py"]
ENTRYPOINT ["/opt/glmav/entrypoint.sh"]
CMD ["sitl"]
