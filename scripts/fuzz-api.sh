#!/usr/bin/env bash
# Fuzz the REST API for a given time: random requests built from the server's OpenAPI
# document (bodies from its schemas, mutated) sent to the application in process, with
# users in two projects. Fails on a 5xx, a panic or an answer that shows one project's
# data to someone outside it (server/tests/api_fuzz.rs; the suite runs the same test
# for 45 s from a fixed seed).
# Usage: scripts/fuzz-api.sh [SECONDS] [SEED]   (default 300 s, seed from the clock)
# The seed is printed at the start and with every failure; pass it to repeat a run.
set -euo pipefail
cd "$(dirname "$0")/.."

export CAPGRASP_FUZZ_SECS="${1:-300}"
export CAPGRASP_FUZZ_SEED="${2:-$(date +%s%N)}"
exec cargo nextest run --workspace --locked --no-capture \
    -E 'test(=random_requests_from_the_openapi_document_never_fail_or_leak)'
