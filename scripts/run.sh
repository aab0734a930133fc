#!/usr/bin/env bash
# Builds the frontend and the release binary, then starts the server at
# http://127.0.0.1:8080 with its embedded SQLite database under ./data.
# Extra arguments go to `capgrasp serve` (e.g. --bind 0.0.0.0:8080 --workers 4).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -x scripts/frontend-build.sh ]; then
  scripts/frontend-build.sh
fi
exec cargo run --release --locked -p capgrasp-server --bin capgrasp -- serve "$@"
