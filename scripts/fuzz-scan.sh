#!/usr/bin/env bash
# Fuzz capgrasp-scan's readers with cargo-fuzz (libFuzzer + AddressSanitizer), each
# target for a bounded time. Usage: scripts/fuzz-scan.sh [SECONDS_PER_TARGET] [TARGET...]
# Needs `cargo install cargo-fuzz`. Uses the nightly toolchain when rustup has one,
# otherwise stable with RUSTC_BOOTSTRAP=1 (cargo-fuzz passes -Zsanitizer=address, a
# nightly-only flag). Crashes are saved under fuzz/artifacts/<target>/; a crash makes
# this script exit non-zero. The starting corpus is fuzz/seeds (valid files in every
# format) plus scan/tests/malformed (the regression corpus).
set -euo pipefail
cd "$(dirname "$0")/.."

secs="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(read_ply read_pcd read_obj read_stl read_xyz read_any)
fi

if ! cargo fuzz --help >/dev/null 2>&1; then
    echo "cargo-fuzz is not installed: run 'cargo install cargo-fuzz'" >&2
    exit 1
fi
toolchain=()
if rustup run nightly rustc --version >/dev/null 2>&1; then
    toolchain=(+nightly)
else
    export RUSTC_BOOTSTRAP=1
fi

status=0
for t in "${targets[@]}"; do
    corpus="fuzz/corpus/$t"
    mkdir -p "$corpus"
    echo "== fuzzing $t for ${secs}s"
    # -rss_limit_mb: a reader that allocates what a header claims would trip it.
    if ! cargo "${toolchain[@]}" fuzz run "$t" "$corpus" fuzz/seeds scan/tests/malformed -- \
        -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -timeout=10 -print_final_stats=1; then
        echo "!! $t found a crash; see fuzz/artifacts/$t/" >&2
        status=1
    fi
done
exit $status
