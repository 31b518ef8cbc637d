#!/usr/bin/env bash
# Sets up everything the project needs on a fresh Debian 12 machine that reaches only the
# package registries: Debian packages, the Python virtual environment with the host package,
# generated protobuf code, and the offline PlatformIO overlay. Idempotent and quick when done.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
cd "$top"

log() { printf '[setup] %s\n' "$*"; }

# ---- Debian packages ---------------------------------------------------------------------
APT_PACKAGES=(
  python3-venv
  gcc-avr avr-libc binutils-avr avrdude arduino-core-avr   # AVR toolchain and Arduino core
  libgtest-dev googletest                                  # firmware unit tests (native)
  nanopb dpkg-dev                                          # nanopb generator; apt-get source
)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "apt-get install ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# ---- Python virtual environment ----------------------------------------------------------
VENV="$top/.venv"
stamp="$VENV/.terresoro-setup"
want="$(cat host/pyproject.toml scripts/setup.sh | sha1sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  log "python venv in .venv"
  [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q --upgrade pip
  "$VENV/bin/pip" install -q -e "host[plot,optimize,dev]" "platformio==6.2.0" "scons==4.11.1"
  echo "$want" > "$stamp"
fi

# ---- Python protobuf classes, generated from proto/ (never committed) ----------------------
pb_out="host/terresoro/link/_pb"
if [ ! -f "$pb_out/terresoro_pb2.py" ] || [ proto/terresoro.proto -nt "$pb_out/terresoro_pb2.py" ]; then
  log "protoc (grpcio-tools) -> $pb_out"
  mkdir -p "$pb_out"
  "$VENV/bin/python" -m grpc_tools.protoc -Iproto --python_out="$pb_out" proto/terresoro.proto
  : > "$pb_out/__init__.py"
fi

log "ready"
