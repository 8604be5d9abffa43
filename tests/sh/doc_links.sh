#!/usr/bin/env bash
# The README, the docs, the scripts and the code point only inside the repository: no mention
# of a ../shared folder (a checkout has none), and every relative Markdown link in README.md,
# docs/*.md, systemd/README.md and tests/sh/README.md names a file or folder that exists.
set -euo pipefail
cd "$(dirname "$0")/../.."
fail=0

while IFS= read -r hit; do
    echo "doc_links: FAIL: $hit: points outside the repository" >&2
    fail=1
done < <(grep -rnE '(\.\./shared|(^|[^A-Za-z0-9_-])shared/[A-Za-z])' \
    README.md BENCHMARKS.md RELIABILITY.md docs scripts src tests systemd scenarios dbc Cargo.toml |
    grep -v '^tests/sh/doc_links.sh:' || true)

shopt -s nullglob
links=0
for md in README.md docs/*.md systemd/README.md tests/sh/README.md scenarios/README.md; do
    [[ -f $md ]] || continue
    dir=$(dirname "$md")
    while IFS= read -r target; do
        target=${target%%#*}
        [[ -z $target || $target == *://* || $target == mailto:* ]] && continue
        links=$((links + 1))
        [[ -e $dir/$target ]] || {
            echo "doc_links: FAIL: $md links to $target, which does not exist" >&2
            fail=1
        }
    done < <(grep -oE '\]\([^)[:space:]]+\)' "$md" | sed -E 's/^\]\((.*)\)$/\1/')
done

((fail == 0)) || exit 1
echo "doc_links: $links relative links resolve, nothing points outside; 1 passed, 0 failed"
