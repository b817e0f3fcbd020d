#!/usr/bin/env bash
# Build the qpkin image and check that it serves: the image's own CMD and HEALTHCHECK, a read-only
# root filesystem with a tmpfs on /tmp only, a probe session, and SIGTERM.
#
#   scripts/image-check.sh [--engine docker|podman] [--tag qpkin:check] [--ticks 600] [--no-build]
#
# Run it from anywhere (it works in the project root). Exit 0 when every check passes. Prints:
# the build time, the image size and what it adds over its base, where those bytes go, the
# seconds from the CMD's start to a passing HEALTHCHECK, the server's warm-up (kernels compiled:
# 0 means the numba cache shipped in the image was valid), the probe session's statuses, and the
# exit code on SIGTERM.
#
# Two ways to run the image, chosen automatically:
# - a container runtime that works (docker, or podman with a usable OCI runtime):
#     <engine> run --read-only --tmpfs /tmp <image>, then the HEALTHCHECK command and the probe
#     through <engine> exec, and <engine> stop (SIGTERM);
# - no runtime that can start a container (a sandbox that refuses namespaces or setrlimit, as on
#   the CI machine): podman builds with --isolation chroot, the image's filesystem is mounted,
#   bound read-only with a tmpfs on /tmp, and the image's CMD runs there by chroot as the image's
#   USER with its ENV and WORKDIR (what the image contains and how it starts is real; namespaces,
#   cgroups and port publishing are not). This path needs root and podman.
# Where the base image python:3.11-slim cannot be pulled, a stand-in with the same layout is
# made once from Debian bookworm's Python 3.11 with debootstrap (it stays in podman's storage,
# so later runs reuse it; and the build reuses its cached layers while pyproject.toml is unchanged).
set -euo pipefail
cd "$(dirname "$0")/.."

engine=${IMAGE_ENGINE:-}
tag=${IMAGE_TAG:-qpkin:check}
ticks=600
build=yes
while [ $# -gt 0 ]; do
  case "$1" in
    --engine) engine=$2; shift 2 ;;
    --tag) tag=$2; shift 2 ;;
    --ticks) ticks=$2; shift 2 ;;
    --no-build) build=""; shift ;;
    *) echo "usage: $0 [--engine docker|podman] [--tag NAME] [--ticks N] [--no-build]" >&2; exit 2 ;;
  esac
done
base=python:3.11-slim
logs=${IMAGE_LOGS:-$(mktemp -d)}
fail() { echo "image-check FAIL: $*"; exit 1; }
step() { echo "image-check: $*"; }

need() {  # command, Debian package
  command -v "$1" >/dev/null 2>&1 && return
  [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null || fail "$1 is missing (install $2)"
  apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$2" >/dev/null
}

if [ -z "$engine" ]; then
  if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then engine=docker; else engine=podman; fi
fi
[ "$engine" = podman ] && need podman podman
command -v "$engine" >/dev/null || fail "no $engine"
need jq jq

# ------------------------------------------------------------------ the base image
if ! "$engine" image inspect "$base" >/dev/null 2>&1 && ! "$engine" pull -q "$base" >/dev/null 2>&1; then
  [ "$engine" = podman ] || fail "cannot pull $base"
  need debootstrap debootstrap
  step "no registry for $base here: making a stand-in from Debian bookworm's Python 3.11 (once per machine)"
  t0=$(date +%s)
  root=$(mktemp -d)
  debootstrap --variant=minbase --include=python3,python3-pip,python3-venv,ca-certificates \
    bookworm "$root" http://deb.debian.org/debian > "$logs/debootstrap.log" 2>&1 \
    || { tail -5 "$logs/debootstrap.log"; fail "debootstrap"; }
  rm -f "$root"/usr/lib/python3.11/EXTERNALLY-MANAGED
  ln -sf /usr/bin/python3 "$root/usr/local/bin/python"
  [ -f /etc/pip.conf ] && cp /etc/pip.conf "$root/etc/pip.conf"
  cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
  rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
  (cd "$root" && tar -c .) | podman import -q - "docker.io/library/$base" >/dev/null
  rm -rf "$root"
  step "stand-in base made in $(( $(date +%s) - t0 )) s"
fi

# ------------------------------------------------------------------ can a container start here?
runtime=""
if "$engine" run --rm --read-only --network none "$base" python3 -c pass >/dev/null 2>&1; then runtime=yes; fi
build_flags=(--network host)
[ "$engine" = podman ] && build_flags+=(--format docker)
[ -z "$runtime" ] && build_flags+=(--isolation chroot)
source_url=$(git remote get-url origin 2>/dev/null || true)
[ -n "$source_url" ] && build_flags+=(--build-arg "QPKIN_SOURCE=$source_url")

# ------------------------------------------------------------------ build
old_id=$("$engine" image inspect "$tag" --format '{{.Id}}' 2>/dev/null || true)
if [ -n "$build" ]; then
  t0=$(date +%s)
  "$engine" build "${build_flags[@]}" -t "$tag" . > "$logs/build.log" 2>&1 \
    || { tail -30 "$logs/build.log"; fail "the image does not build ($logs/build.log)"; }
  step "image built in $(( $(date +%s) - t0 )) s ($engine, $([ -n "$runtime" ] && echo "container runtime" || echo "chroot isolation"))"
  new_id=$("$engine" image inspect "$tag" --format '{{.Id}}')
  if [ -n "$old_id" ] && [ "$old_id" != "$new_id" ]; then "$engine" rmi "$old_id" >/dev/null 2>&1 || true; fi
fi
size=$("$engine" image inspect "$tag" --format '{{.Size}}')
bsize=$("$engine" image inspect "$base" --format '{{.Size}}')
step "image size $(( size / 1000000 )) MB; added over the base $(( (size - bsize) / 1000000 )) MB (target <= 450 MB)"

# ------------------------------------------------------------------ static checks of the built image
inspect=$("$engine" image inspect "$tag" | jq '.[0]')
cfg=$(jq '.Config' <<<"$inspect")
user=$(jq -r '.User // ""' <<<"$cfg"); workdir=$(jq -r '.WorkingDir // "/"' <<<"$cfg")
mapfile -t envs < <(jq -r '.Env[]?' <<<"$cfg")
mapfile -t cmd < <(jq -r '.Cmd[]?' <<<"$cfg")
hc_kind=$(jq -r '(.Healthcheck // .Config.Healthcheck).Test[0] // ""' <<<"$inspect")
mapfile -t hc < <(jq -r '(.Healthcheck // .Config.Healthcheck).Test[1:][]?' <<<"$inspect")
[ "${#cmd[@]}" -gt 0 ] || fail "the image has no CMD"
case "${cmd[0]}" in /bin/sh|sh|/bin/bash|bash) fail "shell-form CMD: ${cmd[*]}" ;; esac
[ "$hc_kind" = CMD ] || fail "HEALTHCHECK is not exec form (${hc_kind:-none})"
[ -n "$user" ] && [ "${user%%:*}" != 0 ] && [ "${user%%:*}" != root ] || fail "the image runs as root"
version=$(python3 -c "import tomllib; print(tomllib.load(open('pyproject.toml', 'rb'))['project']['version'])")
labels=$(jq -c '.Labels // {}' <<<"$cfg")
for key in version source licenses; do
  value=$(jq -r --arg k "org.opencontainers.image.$key" '.[$k] // ""' <<<"$labels")
  [ -n "$value" ] || fail "no OCI label org.opencontainers.image.$key"
done
[ "$(jq -r '."org.opencontainers.image.version"' <<<"$labels")" = "$version" ] \
  || fail "label version differs from pyproject.toml's $version"
secrets=$(printf '%s\n' "${envs[@]}" | grep -iE '^[^=]*(token|passw|secret|api_?key|credential)[^=]*=' || true)
history=$("$engine" history --no-trunc --format '{{.CreatedBy}}' "$tag" \
  | grep -iE '(token|passw|secret|api_?key)[a-z_]*=' || true)
[ -z "$secrets$history" ] || fail "credentials in the image's ENV or build history: $secrets $history"
step "CMD ${cmd[*]} (exec form), HEALTHCHECK ${hc[*]}, USER $user, labels $labels"

# ------------------------------------------------------------------ run it
t_start=0
if [ -n "$runtime" ]; then
  cid=$("$engine" run -d --read-only --tmpfs /tmp "$tag")
  cleanup() { "$engine" rm -f "$cid" >/dev/null 2>&1 || true; }
  trap cleanup EXIT
  t_start=$(date +%s.%N)
  in_image() { "$engine" exec -i "$cid" "$@"; }
  alive() { [ "$("$engine" inspect "$cid" --format '{{.State.Running}}')" = true ]; }
  server_log() { "$engine" logs "$cid" 2>&1; }
  probe_addr=127.0.0.1:50051; hc_extra=()
  stop_server() { "$engine" stop -t 15 "$cid" >/dev/null; rc=$("$engine" inspect "$cid" --format '{{.State.ExitCode}}'); }
else
  [ "$(id -u)" = 0 ] || fail "the chroot path needs root"
  mnt=$(podman image mount "$tag")
  ro=$(mktemp -d)
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  cleanup() {
    [ -n "${srv:-}" ] && kill "$srv" 2>/dev/null || true
    for m in tmp dev proc; do umount "$ro/$m" 2>/dev/null || true; done
    umount "$ro" 2>/dev/null || true
    rmdir "$ro" 2>/dev/null || true
    podman image umount "$tag" >/dev/null 2>&1 || true
  }
  trap cleanup EXIT
  # the image's root, read-only, with a tmpfs on /tmp only (as --read-only --tmpfs /tmp)
  mount --bind "$mnt" "$ro" && mount -o remount,bind,ro "$ro"
  mount --bind /proc "$ro/proc"; mount --bind /dev "$ro/dev"
  mount -t tmpfs -o mode=1777,nosuid,nodev tmpfs "$ro/tmp"
  in_image() { chroot --userspec="$user" "$ro" /usr/bin/env -i "${envs[@]}" sh -c "cd '$workdir' && exec \"\$@\"" sh "$@"; }
  in_image sh -c 'touch /opt/qpkin/.write-test' 2>/dev/null && fail "the root filesystem is writable"
  in_image sh -c 'touch /tmp/.write-test' || fail "/tmp is not writable"
  # the image's CMD; only the ports are appended (the host's network is shared here)
  (exec chroot --userspec="$user" "$ro" /usr/bin/env -i "${envs[@]}" sh -c "cd '$workdir' && exec \"\$@\"" sh \
    "${cmd[@]}" --port "$port" --metrics-port 0) > "$logs/serve.log" 2>&1 &
  srv=$!
  t_start=$(date +%s.%N)
  alive() { kill -0 "$srv" 2>/dev/null; }
  server_log() { cat "$logs/serve.log"; }
  probe_addr=127.0.0.1:$port; hc_extra=(--port "$port")
  stop_server() { kill -TERM "$srv"; rc=0; wait "$srv" || rc=$?; srv=""; }
fi
step "running the image read-only with a tmpfs on /tmp ($([ -n "$runtime" ] && echo "$engine run --read-only --tmpfs /tmp" || echo "chroot into a read-only bind mount; a write to /opt/qpkin failed as it must"))"

up=""
for _ in $(seq 300); do
  alive || { server_log | tail -20; fail "the image's CMD exited"; }
  if in_image "${hc[@]}" "${hc_extra[@]}" >/dev/null 2>&1; then up=yes; break; fi
  sleep 0.2
done
[ -n "$up" ] || { server_log | tail -20; fail "the HEALTHCHECK never passed"; }
t_up=$(date +%s.%N)
warm=$(server_log | grep '"event": "tick_path_warm"' | tail -1)
[ -n "$warm" ] || fail "no tick_path_warm event in the server's log"
serving_ts=$(server_log | grep '"event": "serving"' | tail -1 | jq -r '.ts')
step "SERVING through the image's HEALTHCHECK $(python3 -c "print(f'{$t_up - $t_start:.2f}')") s after the CMD started, as user $user (the server logged serving after $(python3 -c "print(f'{$serving_ts - $t_start:.2f}')") s)"
step "warm-up: $(jq -c '{seconds, seeded_files, jit, compiled, dry_status}' <<<"$warm")"
[ "$(jq -r '.jit' <<<"$warm")" = true ] || fail "the kernels do not run compiled by numba"
[ "$(jq -r '.compiled' <<<"$warm")" = 0 ] \
  || fail "the numba cache in the image is not valid here: compiled $(jq -c '.compiled_kernels' <<<"$warm")"

# a probe session from inside the image, right after SERVING
result=$(in_image python -m qpkin.service.probe --address "$probe_addr" --ticks "$ticks") \
  || { echo "$result"; server_log | tail -20; fail "the probe session did not pass"; }
step "session of $ticks ticks: $(jq -c '{statuses, max_gap_s, state_timeout_s, passed}' <<<"$result")"
late=$(server_log | grep -c '"event": "late_compile"' || true)
[ "$late" = 0 ] || fail "$late kernels were compiled while serving"

step "where the bytes go (/opt/qpkin, MB):"
in_image python - /opt/qpkin < scripts/image_sizes.py | sed 's/^/  /'

stop_server  # sets rc
step "SIGTERM: exit code $rc"
[ "$rc" = 0 ] || { server_log | tail -20; fail "the server did not exit 0 on SIGTERM"; }
step "OK"
