#!/usr/bin/env bash
# Runs every check and test of capgrasp: formatting, clippy, the frontend's unit and
# browser tests, and the Rust test suite (unit, property, integration over real HTTP,
# CLI). Installs what it needs (npm packages, Debian's chromium) when missing.
# The Rust suite runs last so its summary closes the output.
set -euo pipefail
cd "$(dirname "$0")/.."
# A from-scratch run gains nothing from incremental caches, which are most of the
# target folder's size; callers may still opt in.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

step() { printf '\n==> %s\n' "$*"; }

step "no test, default or product code depends on data beside the repository"
scripts/check-no-shared.sh --self-test
scripts/check-no-shared.sh

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets --locked -- -D warnings

if [ -x scripts/frontend-test.sh ]; then
  step "frontend: unit tests and browser tests"
  scripts/frontend-test.sh
fi

if ! cargo nextest --version >/dev/null 2>&1; then
  step "installing cargo-nextest"
  cargo install --locked cargo-nextest
fi

step "doc tests"
cargo test --workspace --locked --doc

step "Rust tests (cargo nextest)"
cargo nextest run --workspace --locked --no-fail-fast
