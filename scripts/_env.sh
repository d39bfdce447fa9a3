# Sourced by scripts/app and scripts/test: choose the Python environment quadsim runs in, and
# install quadsim (editable) with the given extras into it. Sets $PY to that environment's python.
#
# - Inside an active environment (a venv: $VIRTUAL_ENV; a conda env other than base: $CONDA_PREFIX),
#   use it.
# - Otherwise use the project's own virtual environment .venv/ in the checkout, created on first
#   use from the first Python >= 3.11 on PATH (pyenv, Debian's /usr/bin/python3, ...) and reused
#   afterwards. Nothing is ever installed into a system Python (PEP 668 is respected, not bypassed).
# - The versions are the ones in requirements/lock.txt (a pip constraints file; scripts/lock
#   refreshes it). QUADSIM_UNLOCKED=1 installs the newest versions pyproject.toml allows instead.
# - The pip install runs again only when pyproject.toml, the lock, the mode or the extras change (a
#   stamp file in the environment records them), so a second start takes no network and no time.
# QUADSIM_PYTHON=/path/to/python picks the interpreter the venv is created from; QUADSIM_VENV=DIR
# another project environment than .venv (CI's newest-versions run uses .venv-latest).

quadsim_die() { echo "scripts: error: $*" >&2; exit 1; }

quadsim_base_python() {
  # The interpreter .venv is created from: $QUADSIM_PYTHON, else the first Python >= 3.11 on PATH.
  local c
  if [ -n "${QUADSIM_PYTHON:-}" ]; then
    "$QUADSIM_PYTHON" -c 'import sys; raise SystemExit(sys.version_info < (3, 11))' >/dev/null 2>&1 ||
      quadsim_die "QUADSIM_PYTHON=$QUADSIM_PYTHON is not a Python >= 3.11"
    printf '%s\n' "$QUADSIM_PYTHON"; return 0
  fi
  for c in python3 python3.13 python3.12 python3.11 python; do
    if command -v "$c" >/dev/null 2>&1 &&
       "$c" -c 'import sys; raise SystemExit(sys.version_info < (3, 11))' >/dev/null 2>&1; then
      command -v "$c"; return 0
    fi
  done
  return 1
}

quadsim_make_venv() {
  local base="$1" venv="$2" err
  if err=$("$base" -m venv "$venv" 2>&1); then return 0; fi
  rm -rf "$venv"
  # Debian/Ubuntu ship venv's pip bootstrap (ensurepip) separately: python3.X-venv.
  if command -v apt-get >/dev/null 2>&1 && printf '%s' "$err" | grep -qi 'ensurepip\|venv'; then
    local ver pkg SUDO=""
    ver=$("$base" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
    pkg="python${ver}-venv"
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "scripts: $base cannot create a virtual environment; installing Debian's $pkg" >&2
    if { [ -z "$SUDO" ] || command -v sudo >/dev/null 2>&1; } &&
       $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$pkg" >/dev/null &&
       "$base" -m venv "$venv"; then
      return 0
    fi
    rm -rf "$venv"
  fi
  quadsim_die "cannot create $venv with $base: ${err##*$'\n'}
  (on Debian/Ubuntu: apt-get install python3-venv; or activate any Python >= 3.11 environment and rerun)"
}

quadsim_env() {
  # $1: pip extras, e.g. "all,test" or "" (none). Sets PY.
  local extras="$1" root venv spec prefix stamps stamp want
  root="$(pwd)"
  if [ -n "${VIRTUAL_ENV:-}" ] && [ -x "$VIRTUAL_ENV/bin/python" ]; then
    PY="$VIRTUAL_ENV/bin/python"
  elif [ -n "${CONDA_PREFIX:-}" ] && [ "${CONDA_DEFAULT_ENV:-}" != "base" ] && [ -x "$CONDA_PREFIX/bin/python" ]; then
    PY="$CONDA_PREFIX/bin/python"
  else
    venv="${QUADSIM_VENV:-$root/.venv}"
    if [ ! -x "$venv/bin/python" ]; then
      local base
      base=$(quadsim_base_python) || quadsim_die "no Python >= 3.11 found on PATH (set QUADSIM_PYTHON=/path/to/python3.11+)"
      echo "scripts: creating the project environment $venv from $base" >&2
      quadsim_make_venv "$base" "$venv"
    fi
    PY="$venv/bin/python"
  fi
  "$PY" -c 'import sys; raise SystemExit(sys.version_info < (3, 11))' ||
    quadsim_die "$PY is older than Python 3.11"

  spec="."; [ -n "$extras" ] && spec=".[$extras]"
  prefix="$("$PY" -c 'import sys; print(sys.prefix)')"
  # One stamp per checkout and extras set; any current stamp will do for the app (no extras).
  stamps="$prefix/.quadsim-install-$(printf %s "$root" | cksum | cut -d' ' -f1)"
  local lock="requirements/lock.txt" constraint=()
  if [ "${QUADSIM_UNLOCKED:-0}" = "1" ]; then
    want="$(cksum < pyproject.toml) unlocked"
  else
    [ -f "$lock" ] || quadsim_die "$lock is missing (scripts/lock writes it; QUADSIM_UNLOCKED=1 installs without it)"
    want="$(cksum < pyproject.toml) $(cksum < "$lock")"
    constraint=(-c "$lock")
  fi
  # Installed means: importable from a neutral folder, and from this checkout (an environment holds
  # one editable quadsim; another checkout's install does not count).
  if (cd / && "$PY" -c 'import os, sys, quadsim, quadsim_app.assets
r = os.path.realpath(sys.argv[1]) + os.sep
sys.exit(0 if all(os.path.realpath(m.__file__).startswith(r) for m in (quadsim, quadsim_app.assets)) else 1)' "$root") \
      >/dev/null 2>&1; then
    local candidates=("$stamps-${extras:-base}")
    [ -z "$extras" ] && candidates+=("$stamps"-*)
    [ "$extras" = "all" ] && candidates+=("$stamps-all,test")
    for stamp in "${candidates[@]}"; do
      [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && return 0
    done
  fi
  echo "scripts: installing quadsim${extras:+ [$extras]} (editable, ${constraint[*]:-newest versions}) into $prefix" >&2
  if ! "$PY" -m pip --version >/dev/null 2>&1; then  # e.g. a venv made --without-pip (uv's default)
    "$PY" -m ensurepip --upgrade >/dev/null 2>&1 || quadsim_die "$PY has no pip and ensurepip failed"
  fi
  "$PY" -m pip install -q --disable-pip-version-check "${constraint[@]}" -e "$spec" ||
    quadsim_die "pip install -e $spec ${constraint[*]} failed"
  printf %s "$want" > "$stamps-${extras:-base}"
}
