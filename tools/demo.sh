#!/usr/bin/env bash
# The demo command: set up (or refresh) the environments, then import the sample take headless.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/tools/setup.sh"
exec "$root/.venv/bin/python" "$root/tools/demo.py" "$@"
