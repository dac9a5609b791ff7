#!/usr/bin/env bash
# Install kbgrasp with its test extra into .venv, then run the test suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -k knife
EXTRAS="[test]"
source "$(dirname "$0")/_venv.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m pytest "$@"
