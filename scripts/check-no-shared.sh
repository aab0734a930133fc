#!/usr/bin/env bash
# Fails when a test, a default or product code names the development data folder that
# sits beside the repository on the project's own machines (`../shared`, `shared/data`).
# A clone has nothing beside it: tests read the files vendored in tests/data
# (tests/data/README.md), defaults need no files, and a tool that uses the large data
# takes its folder as an argument.
#
# Allowed: documentation (*.md) and the shipped weights' recipes
# (models/weights/**/*_recipe.json), which record the dataset the weights were trained on.
#
# Usage: scripts/check-no-shared.sh [DIR]   (DIR: a git work tree, default this repository)
#        scripts/check-no-shared.sh --self-test
set -euo pipefail

# `../shared` as a path component, or `shared/data`.
PATTERN='(\.\./shared([^A-Za-z0-9_.-]|$))|((^|[^A-Za-z0-9_-])shared/data([^A-Za-z0-9_-]|$))'

# Prints the offending lines of the work tree DIR (tracked and untracked files, ignored
# ones aside); returns 1 when there are any.
scan() {
  local dir="$1" hits
  hits="$(git -C "$dir" grep --untracked -n -I -E "$PATTERN" -- . \
    ':(exclude,glob)**/*.md' \
    ':(exclude,glob)models/weights/**/*_recipe.json' \
    ':(exclude)scripts/check-no-shared.sh' || true)"
  if [ -n "$hits" ]; then
    printf '%s\n' "$hits"
    return 1
  fi
}

self_test() {
  local tmp
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' RETURN
  git -C "$tmp" init -q
  mkdir -p "$tmp/src" "$tmp/models/weights/a" "$tmp/docs"
  echo 'Build with `../shared/data/objects` for speed.' >"$tmp/docs/notes.md"
  echo '{"path": "../shared/data/objects/random"}' >"$tmp/models/weights/a/sampler_recipe.json"
  echo 'const WASM: &str = "wasm-bindgen-shared"; // ../shared_things' >"$tmp/src/ok.rs"
  scan "$tmp" >/dev/null || { echo "self-test: allowed references were reported" >&2; return 1; }
  for line in \
    'const D: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data");' \
    "export const DATA = path.resolve(REPO, '../shared');" \
    'pub const MESHES: &str = "/work/shared/data/objects/random";'; do
    printf '%s\n' "$line" >"$tmp/src/bad.rs"
    if scan "$tmp" >/dev/null; then
      echo "self-test: missed $line" >&2
      return 1
    fi
    # A tracked file as well as an untracked one.
    git -C "$tmp" add src/bad.rs
    if scan "$tmp" >/dev/null; then
      echo "self-test: missed (tracked) $line" >&2
      return 1
    fi
    git -C "$tmp" rm -q --cached src/bad.rs
  done
  echo "check-no-shared: self-test passed"
}

if [ "${1:-}" = "--self-test" ]; then
  self_test
  exit
fi

root="${1:-$(cd "$(dirname "$0")/.." && pwd)}"
if ! scan "$root"; then
  cat >&2 <<'EOF'

These lines name the development data folder beside the repository, which a clone
does not have. Tests: read the files vendored in tests/data (add the few you need, with
their licence, to tests/data/README.md) or generate the data in code. Tools: take the
folder as an argument. Docs (*.md) may name it.
EOF
  exit 1
fi
echo "check-no-shared: no test, default or product code names ../shared"
