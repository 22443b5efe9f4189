#!/usr/bin/env bash
# One entry point for a fresh machine.
#   bash scripts/dev.sh demo [abhsmc demo options]   set up .venv, run the demo
#   bash scripts/dev.sh test [pytest options]         set up .venv (+ Chromium, the AVR toolchain, simavr), run lint and all tests,
#                                                     two workers per core (pytest-xdist; -n 0 runs them in one process)
#   bash scripts/dev.sh setup                         set up .venv only (with the benchmarks' peers)
# Every command installs the whole product (the extra "all"; `pip install abhsmc` alone is the algorithm core).
#   bash scripts/dev.sh lock                          re-resolve the newest versions into constraints.txt
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
PY=${PYTHON:-python3}

need_sudo() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

setup_venv() {
  if [ ! -x "$VENV/bin/python" ]; then
    echo "== creating $VENV"
    "$PY" -m venv "$VENV"
  fi
  # pip is quiet unless something goes wrong; the stamp skips re-installs when pyproject and the
  # constraints are unchanged. Every install is pinned by constraints.txt (refresh: dev.sh lock).
  local stamp="$VENV/.installed-$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)-$1"
  if [ ! -f "$stamp" ]; then
    echo "== installing the project into $VENV ($1)"
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip
    local extras
    case "$1" in
      dev) extras="[dev]" ;;
      all) extras="[dev,bench]" ;;
      *) extras="[all]" ;;
    esac
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q -c constraints.txt -e ".$extras"
    touch "$stamp"
  fi
}

lock() {
  # resolve the newest versions that pyproject.toml admits in a throw-away venv and pin them all
  local tmp
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' RETURN
  echo "== resolving the newest versions pyproject.toml admits (in $tmp)"
  "$PY" -m venv "$tmp/venv"
  "$tmp/venv/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip
  "$tmp/venv/bin/python" -m pip install --disable-pip-version-check -q ".[dev,bench]"
  {
    echo "# Every package the project installs, pinned (pip constraints). Written by: bash scripts/dev.sh lock"
    "$tmp/venv/bin/python" -m pip freeze --exclude abhsmc --exclude pip | LC_ALL=C sort -f
  } > constraints.txt
  echo "== wrote constraints.txt ($(grep -vc '^#' constraints.txt) packages); run the tests, then commit it"
}

setup_browser() {
  if [ ! -x /usr/bin/chromium ]; then
    echo "== installing Debian chromium for the browser tests"
    need_sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive need_sudo apt-get install -y -qq chromium >/dev/null
  fi
  if ! command -v node >/dev/null; then
    echo "== installing Debian nodejs for the tests of the page's number and scale modules"
    need_sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive need_sudo apt-get install -y -qq nodejs >/dev/null
  fi
}

setup_firmware() {
  # the firmware tests build the Mega 2560 firmware and run it on the simulated chip
  if ! command -v avr-gcc >/dev/null || ! command -v simavr >/dev/null || [ ! -f /usr/include/simavr/sim_avr.h ]; then
    echo "== installing Debian's AVR toolchain and simavr for the firmware tests"
    need_sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive need_sudo apt-get install -y -qq make gcc g++ gcc-avr avr-libc binutils-avr \
      simavr libsimavr-dev libsimavrparts1 >/dev/null
  fi
}

warm_kernels() {
  # numba compiles each kernel on its first call and keeps it in its cache (__pycache__ beside the code).
  # On a fresh clone the test workers that start together would each compile the same kernels; here they
  # are compiled once, two processes at a time, by short runs whose results are thrown away (a run that
  # fails leaves its kernels to the tests). Skipped once the simulator's batch loop is in the cache.
  if [ -n "${NUMBA_CACHE_DIR:-}" ] || compgen -G "sim/__pycache__/_kernels.run_batch-*.nbi" >/dev/null; then return; fi
  local t0=$SECONDS tmp nav
  tmp=$(mktemp -d)
  echo "== compiling the numba kernels once (short runs of nav, run and map; the test workers load them)"
  "$VENV/bin/abhsmc" nav examples/worlds/paper_experiment_scan_matching.yaml --max-time-s 2 --quiet --no-figure \
    --out "$tmp/nav" >/dev/null 2>&1 &
  nav=$!
  "$VENV/bin/abhsmc" run examples/scenarios/line_nominal_abhsmc.yaml --duration-s 0.1 --quiet \
    --out "$tmp/run.json" >/dev/null 2>&1 || true
  "$VENV/bin/abhsmc" map examples/worlds/paper_experiment_mapping.yaml --max-time-s 2 --quiet --no-figure \
    --out "$tmp/map" >/dev/null 2>&1 || true
  wait "$nav" || true
  rm -rf "$tmp"
  echo "   in $((SECONDS - t0)) s"
}

cmd=${1:-}
shift || true
case "$cmd" in
  setup) setup_venv all ;;
  lock) lock ;;
  demo)
    setup_venv runtime
    exec "$VENV/bin/abhsmc" demo "$@"
    ;;
  test)
    setup_venv dev
    setup_browser
    setup_firmware
    if [ ! -x tools/typecheck/node_modules/.bin/tsc ]; then
      echo "== installing the pinned typescript for the page's type check (tools/typecheck)"
      command -v npm >/dev/null || DEBIAN_FRONTEND=noninteractive need_sudo apt-get install -y -qq npm >/dev/null
      npm ci --prefix tools/typecheck --no-audit --no-fund >/dev/null
    fi
    echo "== ruff"
    "$VENV/bin/ruff" check .
    warm_kernels
    echo "== pytest"
    # two workers per core (ABHSMC_TEST_WORKERS overrides): many tests spend their time waiting for servers,
    # robots and subprocesses, so a second worker per core fills the wait (a clean clone on two cores: 6 min
    # 51 s with four workers, 7 min 17 s to 8 min 29 s with two); each test module stays on one worker
    # (tests/conftest.py). The real-browser
    # tests measure the page's latency and frame rate, so a whole-suite run keeps them for afterwards,
    # with the machine to themselves. pytest's exit 5 ("no test collected" in one of the two parts, e.g.
    # with a -k that selects none there) is not a failure.
    workers=${ABHSMC_TEST_WORKERS:-$(( $(nproc) * 2 ))}
    for arg in "$@"; do
      case "$arg" in
        tests*|*.py|*::*)  # paths named: one run over just those
          exec "$VENV/bin/python" -m pytest -n "$workers" --dist loadfile "$@" ;;
      esac
    done
    rc=0
    "$VENV/bin/python" -m pytest -n "$workers" --dist loadfile --ignore=tests/browser "$@" || rc=$?
    [ "$rc" = 5 ] && rc=0
    echo "== pytest: the real-browser tests"
    brc=0
    "$VENV/bin/python" -m pytest tests/browser "$@" || brc=$?
    [ "$brc" = 5 ] && brc=0
    if [ "$rc" != 0 ]; then exit "$rc"; fi
    exit "$brc"
    ;;
  *)
    echo "usage: bash scripts/dev.sh demo|test|setup|lock [options]" >&2
    exit 2
    ;;
esac
