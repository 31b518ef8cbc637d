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
  clang-14 libclang-rt-14-dev                              # libFuzzer + ASan/UBSan (bench/fuzz_firmware.sh)
  simavr libsimavr-dev libsimavrparts1 libelf1             # the uno image under simavr (tools/avr-emulator)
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

# ---- nanopb C runtime (pb_encode.c, pb_decode.c, pb_common.c) --------------------------
# Debian ships the runtime sources only in its source package; the generator (package nanopb)
# is the same 0.4.7 release, so generated code and runtime always match.
NANOPB_DIR="$top/.deps/nanopb"
if [ ! -f "$NANOPB_DIR/pb_decode.c" ]; then
  log "nanopb runtime: apt-get source nanopb -> .deps/nanopb"
  # Source packages need a deb-src entry; if apt has none for nanopb, add one derived from the
  # machine's own apt sources (same URIs, suites, components, Signed-By: scripts/apt_deb_src.py),
  # so a machine behind its own mirror or proxy keeps using it. No mirror is named here.
  if ! apt-cache showsrc nanopb 2>/dev/null | grep -q "^Package: nanopb"; then
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
    entry=$(python3 scripts/apt_deb_src.py) || { echo "[setup] no apt source to derive a deb-src entry from (/etc/apt/sources.list*)" >&2; exit 1; }
    printf '%s\n' "$entry" | $SUDO tee /etc/apt/sources.list.d/terresoro-deb-src.sources >/dev/null
    $SUDO apt-get update -qq
  fi
  tmp=$(mktemp -d)
  (cd "$tmp" && apt-get source -qq --download-only nanopb >/dev/null 2>&1 && dpkg-source -x --skip-patches nanopb_*.dsc src >/dev/null 2>&1)
  mkdir -p "$NANOPB_DIR"
  cp "$tmp"/src/pb.h "$tmp"/src/pb_common.[ch] "$tmp"/src/pb_encode.[ch] "$tmp"/src/pb_decode.[ch] "$NANOPB_DIR"/
  cp "$tmp"/src/LICENSE.txt "$NANOPB_DIR"/ 2>/dev/null || true
  rm -rf "$tmp"
fi

# ---- Python virtual environment ----------------------------------------------------------
VENV="$top/.venv"
stamp="$VENV/.terresoro-setup"
PIP_TOOLS=("platformio==6.2.0" "scons==4.11.1")   # pinned together: see tools/pio-offline/README.md
want="$( (cat host/pyproject.toml; echo "${PIP_TOOLS[*]}") | sha1sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  log "python venv in .venv"
  [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
  pip_log="$VENV/pip-install.log"
  if ! { "$VENV/bin/pip" install -q --upgrade pip &&
         "$VENV/bin/pip" install -q -e "host[plot,optimize,dev,sweep]" "${PIP_TOOLS[@]}"; } >"$pip_log" 2>&1; then
    cat "$pip_log" >&2; echo "[setup] pip install failed (log above)" >&2; exit 1
  fi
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

# ---- PlatformIO without its registry: the offline overlay (tools/pio-offline/README.md) ------
core="$top/.pio-core"
mkdir -p "$core/packages" "$top/.pio-offline"
if ! cmp -s tools/pio-offline/tool-scons/package.json "$core/packages/tool-scons/package.json"; then
  rm -rf "$core/packages/tool-scons"
  cp -r tools/pio-offline/tool-scons "$core/packages/tool-scons"
fi
cp tools/pio-offline/offline.ini "$top/.pio-offline/offline.ini"

log "ready"
