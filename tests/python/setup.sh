#!/usr/bin/env bash
# The Python environment the tests use as independent clients: `jsonschema` (checks scene
# files against `medrob schema`), `pyigtl` (an OpenIGTLink client, for `medrob serve`), and
# pandas (with pyarrow) and polars (they read a study's Parquet table back), and PyYAML
# (reads the Kubernetes manifest `sweep --emit k8s` writes).
# Created once in $MEDROB_VENV (default $HOME/.cache/medrob-venv) from PyPI; prints its
# python's path.
set -euo pipefail
venv="${MEDROB_VENV:-${HOME:-/tmp}/.cache/medrob-venv}"
want="jsonschema==4.23.0 pyigtl==0.3.4 numpy pandas==2.2.3 pyarrow==18.1.0 polars==1.17.1 pyyaml==6.0.2"
stamp="$venv/.medrob-requirements"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python3 -m venv "$venv" >&2
  "$venv/bin/python" -m pip install -q --disable-pip-version-check $want >&2
  echo "$want" > "$stamp"
fi
echo "$venv/bin/python"
