# qpkin controller service image.
#
#   docker build -t qpkin .
#   docker run --rm -p 50051:50051 -p 9100:9100 qpkin
#
# Stage 1 builds the qpkin wheel; stage 2 installs it (and its dependencies) into a clean
# python:3.11-slim, runs as an unprivileged user and serves the packaged panda config.

FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY qpkin ./qpkin
RUN pip wheel --no-cache-dir --no-deps --wheel-dir /dist .

FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    QPKIN_HOST=0.0.0.0 \
    NUMBA_CACHE_DIR=/var/cache/qpkin/numba
COPY --from=build /dist/ /tmp/dist/
RUN pip install --no-cache-dir /tmp/dist/*.whl \
    && rm -rf /tmp/dist \
    && groupadd --system --gid 10001 qpkin \
    && useradd --system --create-home --uid 10001 --gid 10001 --shell /usr/sbin/nologin qpkin \
    && mkdir -p /var/cache/qpkin/numba \
    && python -c "import qpkin.kernels as k; k.warmup()" \
    && chown -R 10001:10001 /var/cache/qpkin
COPY --from=build /src/qpkin/configs/panda_circle.yaml /etc/qpkin/panda.yaml
USER 10001:10001
WORKDIR /home/qpkin
EXPOSE 50051 9100
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD ["qpkin", "health", "--timeout", "3"]
CMD ["qpkin", "serve", "--config", "/etc/qpkin/panda.yaml"]
