#!/usr/bin/env bash
# Creates the environment of the Ray driver and its tests: distributed/.venv with the pinned
# requirements and esd-replay-ray itself (editable). Usage: distributed/setup.sh [VENV_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=${1:-$here/.venv}
req=$here/requirements.txt
stamp=$venv/.requirements.sha256
want=$(cat "$req" "$here/pyproject.toml" | sha256sum | cut -d' ' -f1)
if [ -x "$venv/bin/esd-replay-ray" ] && [ "$(cat "$stamp" 2>/dev/null)" = "$want" ]; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e "$here"
echo "$want" > "$stamp"
