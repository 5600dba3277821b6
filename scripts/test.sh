#!/usr/bin/env bash
# Set up the environment and run the default test suite (slow checks: scripts/test.sh -m slow).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest -q "$@"
