#!/usr/bin/env bash
# Fuzz the REST API for a given time: random requests built from the server's OpenAPI
# document (bodies from its schemas, mutated) against a real server on loopback, with
# users in two projects. Fails on a 5xx, a dropped connection (a panic) or an answer
# that shows one project's data to someone outside it.
# Usage: scripts/fuzz-api.sh [SECONDS] [SEED]   (default 300 s, seed from the clock)
# The seed is printed at the start and with every failure; pass it to repeat a run.
set -euo pipefail
cd "$(dirname "$0")/.."

export CAPGRASP_FUZZ_SECS="${1:-300}"
if [ -n "${2:-}" ]; then
    export CAPGRASP_FUZZ_SEED="$2"
fi
exec cargo test --locked -p capgrasp-server --test api_fuzz -- --nocapture
