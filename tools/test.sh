#!/usr/bin/env bash
# The test command: set up (or refresh) the environments, lint, then run the whole suite.
#   bash tools/test.sh                   everything
#   bash tools/test.sh -m "not blender"  the fast core tests only (no bpy)
#   bash tools/test.sh -m "not slow"     everything but Cycles captures and the second Blender
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/tools/setup.sh"
cd "$root"
.venv/bin/ruff check .
.venv/bin/ruff format --check .
exec .venv/bin/python -m pytest -q -p no:cacheprovider "$@" tests
