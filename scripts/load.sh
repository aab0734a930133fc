#!/usr/bin/env bash
# Load figures of the REST API, for one or more `capgrasp` binaries side by side:
# each is started on a fresh data folder (demo project, no job workers), seeded with
# 100 objects and a grasp set of 200 grasps, and then 64 concurrent clients read
# `GET /api/v1/objects?limit=50` and `GET /api/v1/grasp-sets/{id}` for SECONDS each
# (server/examples/load_bench.rs): requests/s, p50, p99, errors and the server's
# peak RSS. Every binary is measured by the same load generator in the same run.
#
# Usage: scripts/load.sh [--seconds N] [--clients N] BINARY [BINARY...]
#   e.g. build a "before" binary from another checkout and compare it with this one:
#   git worktree add /tmp/before <commit> && cargo build --release --manifest-path \
#       /tmp/before/Cargo.toml -p capgrasp-server --bin capgrasp
#   scripts/load.sh /tmp/before/target/release/capgrasp target/release/capgrasp
# With no BINARY, builds and measures this tree's release binary.
# LOAD_PROFILE=dev builds the load generator without --release (faster to build,
# but the generator itself then spends more CPU per request).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=10
clients=64
bins=()
while [ $# -gt 0 ]; do
    case "$1" in
        --seconds) seconds="$2"; shift 2 ;;
        --clients) clients="$2"; shift 2 ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) bins+=("$1"); shift ;;
    esac
done

profile_flag=(--release)
profile_dir=release
if [ "${LOAD_PROFILE:-release}" = dev ]; then
    profile_flag=()
    profile_dir=debug
fi
if [ ${#bins[@]} -eq 0 ]; then
    cargo build --locked "${profile_flag[@]}" -p capgrasp-server --bin capgrasp
    bins=("target/$profile_dir/capgrasp")
fi
cargo build --locked "${profile_flag[@]}" -p capgrasp-server --example load_bench
gen="target/$profile_dir/examples/load_bench"

token="load-token-$RANDOM$RANDOM"
summary=()
for bin in "${bins[@]}"; do
    if [ ! -x "$bin" ]; then
        echo "not an executable: $bin" >&2
        exit 2
    fi
    dir="$(mktemp -d)"
    port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
    CAPGRASP_ADMIN_TOKEN="$token" RUST_LOG=warn "$bin" serve --workers 0 \
        --bind "127.0.0.1:$port" --data-dir "$dir" --frontend "$dir/none" >"$dir/server.log" 2>&1 &
    pid=$!
    for _ in $(seq 1 300); do
        curl -fsS "http://127.0.0.1:$port/api/v1/health" >/dev/null 2>&1 && break
        sleep 0.2
    done
    echo "== $bin (pid $pid)"
    out="$("$gen" --url "http://127.0.0.1:$port" --token "$token" --clients "$clients" \
        --seconds "$seconds" --server-pid "$pid")" || status=$?
    echo "$out" | grep -v '^{'
    summary+=("$bin $(echo "$out" | grep '^{')")
    kill "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    rm -rf "$dir"
done
echo
echo "== summary (JSON per binary)"
printf '%s\n' "${summary[@]}"
exit "${status:-0}"
