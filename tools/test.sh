#!/usr/bin/env bash
# The test command: set up (or refresh) the environments, then run the whole suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/tools/setup.sh"
cd "$root"
exec .venv/bin/python -m pytest -q -p no:cacheprovider "$@" tests
