#!/usr/bin/env bash
# Run a kbgrasp subcommand, installing kbgrasp into .venv on first use.
#   scripts/run.sh smoke            # the main job on its defaults
#   scripts/run.sh --help
source "$(dirname "$0")/_venv.sh"
exec "$ROOT/.venv/bin/kbgrasp" "$@"
