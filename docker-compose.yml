# The qpkin service and the simulated driver example (examples/service_sim.py).
#
#   docker compose up --build
#
# `sim` waits until `qpkin` is healthy (the image's HEALTHCHECK runs `qpkin health`, SERVING once
# the tick path is warm), then drives a MuJoCo-simulated panda through the service at 500 Hz
# with a 20 Hz commander. Both run as the image runs in scripts/image-check.sh: the image's own
# CMD, a read-only root filesystem and a tmpfs on /tmp (the numba cache is copied there).
services:
  qpkin:
    build: .
    image: qpkin:latest
    read_only: true
    tmpfs:
      - /tmp
    ports:
      - "50051:50051"   # gRPC
      - "9100:9100"     # Prometheus /metrics
      - "50052:50052/udp"  # the datagram tick path (QPKIN_UDP in the image)
    # lets `qpkin serve --realtime` (or QPKIN_REALTIME=1) use SCHED_FIFO as the image's
    # unprivileged user; without it the server logs realtime_unavailable and serves anyway
    ulimits:
      rtprio: 99
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 10s

  sim:
    build: .            # the same image (cached layers): nothing to pull
    image: qpkin:latest
    read_only: true
    tmpfs:
      - /tmp
    depends_on:
      qpkin:
        condition: service_healthy
    volumes:
      - ./examples:/opt/qpkin/examples:ro
    command: ["python", "/opt/qpkin/examples/service_sim.py", "--address", "qpkin:50051", "--duration", "0"]
    restart: "no"
