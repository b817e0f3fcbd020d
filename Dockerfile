# qpkin controller service image.
#
#   docker build -t qpkin .
#   docker run --rm --read-only --tmpfs /tmp -p 50051:50051 -p 9100:9100 qpkin
#   scripts/image-check.sh            # build it and check it (docker/podman, or chroot)
#
# Stage 1 installs the service's dependencies and then qpkin into a virtual environment
# (/opt/qpkin), drops the test suites and debug symbols the wheels ship, and pre-compiles the
# numba kernels of the served config into /opt/qpkin/numba-cache. Stage 2 is a clean
# python:3.11-slim with that environment, an unprivileged user and no build tools. Only what
# serving needs is installed: the `report` extra (matplotlib) and MuJoCo's OpenGL rendering are
# not (docs/docker.md).
#
# The root filesystem can be read-only: the server writes nothing but the numba cache, which it
# copies at start from the read-only seed in the image into $NUMBA_CACHE_DIR on the /tmp tmpfs.

FROM python:3.11-slim AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends binutils \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
# The dependencies first, from pyproject.toml alone: this layer stays cached while only
# qpkin's code changes.
COPY pyproject.toml ./
RUN python -m venv --without-pip /opt/qpkin \
    && python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
       > /tmp/requirements.txt \
    && python -m pip --python /opt/qpkin/bin/python install --no-cache-dir -r /tmp/requirements.txt
# What serving never reads: the wheels' test suites, and the debug symbols of the shared
# libraries (≈ 35 MB, most of it libllvmlite). Libraries with an RPATH, and those vendored in
# *.libs, were rewritten by auditwheel's patchelf, and strip would break them: they are kept.
RUN find /opt/qpkin/lib -depth -type d -name tests -path '*/site-packages/*' -exec rm -rf {} + \
    && find /opt/qpkin/lib -type f \( -name '*.so' -o -name '*.so.*' \) -not -path '*.libs/*' -exec sh -c \
       'for lib; do readelf -d "$lib" | grep -qE "RPATH|RUNPATH" || strip --strip-unneeded "$lib"; done' sh {} +
COPY README.md ./
COPY qpkin ./qpkin
RUN python -m pip --python /opt/qpkin/bin/python install --no-cache-dir --no-deps .
# the kernels of the served config, compiled into the cache that the image ships read-only; run
# from / so that the installed qpkin is imported, not /src/qpkin (numba keys its cache by the
# source file's path)
ENV NUMBA_CACHE_DIR=/opt/qpkin/numba-cache
WORKDIR /
RUN /opt/qpkin/bin/python -m qpkin.service.warm /src/qpkin/configs/panda_circle.yaml

FROM python:3.11-slim
ARG QPKIN_SOURCE=unknown
LABEL org.opencontainers.image.title="qpkin" \
      org.opencontainers.image.description="qpkin kinematic task controller: the gRPC controller service" \
      org.opencontainers.image.version="0.1.0" \
      org.opencontainers.image.licenses="Apache-2.0" \
      org.opencontainers.image.source="${QPKIN_SOURCE}"
ENV PATH=/opt/qpkin/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/tmp/qpkin/numba \
    QPKIN_NUMBA_CACHE_SEED=/opt/qpkin/numba-cache \
    QPKIN_UDP=50052
RUN groupadd --system --gid 10001 qpkin \
    && useradd --system --no-create-home --home-dir /nonexistent --uid 10001 --gid 10001 \
       --shell /usr/sbin/nologin qpkin
COPY --from=build /opt/qpkin /opt/qpkin
COPY --from=build /src/qpkin/configs/panda_circle.yaml /etc/qpkin/panda.yaml
USER 10001:10001
WORKDIR /tmp
# 50052/udp: the datagram tick path (QPKIN_UDP, `qpkin serve --udp`)
EXPOSE 50051 9100 50052/udp
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["qpkin", "health", "--timeout", "3"]
# --host 0.0.0.0: `qpkin serve` binds 127.0.0.1 by default; in a container the service must be
# reachable through the published ports, i.e. on all of the container's interfaces.
CMD ["qpkin", "serve", "--config", "/etc/qpkin/panda.yaml", "--host", "0.0.0.0"]
