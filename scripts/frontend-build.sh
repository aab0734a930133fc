#!/usr/bin/env bash
# Builds the workbench (frontend/) into frontend/dist, which `capgrasp serve` serves.
# Idempotent: npm packages are installed from the lockfile only when they changed, and
# the bundle is rebuilt only when a source file is newer than the last build.
set -euo pipefail
cd "$(dirname "$0")/../frontend"

if ! command -v npm >/dev/null 2>&1; then
  echo "frontend-build: npm not found; install Node.js 20 or newer" >&2
  exit 1
fi

stamp=node_modules/.capgrasp-lock.sha256
want=$(sha256sum package-lock.json | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  npm ci --no-audit --no-fund --loglevel=error
  echo "$want" > "$stamp"
fi

if [ -f dist/index.html ] && [ -z "${CAPGRASP_FORCE_FRONTEND_BUILD:-}" ] \
  && [ -z "$(find index.html vite.config.ts tsconfig.json package-lock.json src -newer dist/index.html -print -quit)" ]; then
  echo "frontend-build: frontend/dist is up to date"
  exit 0
fi

npx tsc --noEmit
npx vite build --logLevel warn
echo "frontend-build: built frontend/dist"
