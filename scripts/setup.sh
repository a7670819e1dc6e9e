#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv and install phri-study into it.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
# uv resolves the same versions as pip (the two environments' freezes are identical) and
# installs them about eight times faster on a 2-core machine; pip is the fallback.
if ! { .venv/bin/python -m pip install -q "uv>=0.5" \
       && .venv/bin/uv pip install -q --python .venv/bin/python -e ".[test,franka,dask]"; }; then
  echo "setup: uv failed; installing with pip" >&2
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[test,franka,dask]"
fi
