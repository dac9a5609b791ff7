# Sourced by run.sh and test.sh: make .venv (once) and install kbgrasp into it.
# EXTRAS selects optional dependency groups, e.g. EXTRAS="[test]".
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-python3}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
if [ ! -x "$ROOT/.venv/bin/python" ]; then
  "$PY" -m venv "$ROOT/.venv"
  "$ROOT/.venv/bin/pip" install --quiet --upgrade pip
fi
stamp="$ROOT/.venv/.kbgrasp-installed${EXTRAS:-}"
if [ ! -f "$stamp" ] || [ "$ROOT/pyproject.toml" -nt "$stamp" ]; then
  "$ROOT/.venv/bin/pip" install --quiet -e "$ROOT${EXTRAS:-}"
  touch "$stamp"
fi
