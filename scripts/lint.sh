#!/usr/bin/env bash
# Lint (ruff, with the rules in pyproject.toml) and type-check rem2d_mj/ (mypy, configured there too).
# Exits non-zero on any finding. Needs the environment of scripts/setup.sh (the test extra has both).
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/python -m ruff check .
.venv/bin/python -m mypy
