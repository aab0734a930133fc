#!/usr/bin/env bash
# The workbench's tests: TypeScript type check, vitest unit tests of the logic modules,
# then browser tests in headless Chromium against a real `capgrasp serve`.
# Installs what is missing: npm packages (from the lockfiles) and Debian's chromium.
# CAPGRASP_SKIP_E2E=1 runs only the unit tests.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"

step() { printf '\n--> %s\n' "$*"; }

step "frontend: build (npm ci + vite build)"
scripts/frontend-build.sh

step "frontend: unit tests (vitest)"
(cd frontend && npx vitest run)

if [ -n "${CAPGRASP_SKIP_E2E:-}" ]; then
  echo "CAPGRASP_SKIP_E2E set: browser tests skipped"
  exit 0
fi

step "e2e: browser and server"
if [ ! -x /usr/bin/chromium ]; then
  echo "installing Debian's chromium for the browser tests"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi
(cd tests/e2e && if [ ! -d node_modules/playwright-core ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then npm ci --no-audit --no-fund --loglevel=error; fi)

bin="${CAPGRASP_BIN:-$root/target/debug/capgrasp}"
if [ -z "${CAPGRASP_BIN:-}" ]; then
  # cargo is a no-op when the binary is fresh.
  cargo build --locked -p capgrasp-server --bin capgrasp
fi
export CAPGRASP_BIN="$bin"

step "e2e: workbench tests (screenshots in artifacts/screenshots/)"
cd tests/e2e
node --test --test-concurrency=1 --test-reporter=spec --test-timeout=600000 ./*.test.mjs
