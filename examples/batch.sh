#!/usr/bin/env bash
# Match several pairs with `sfop match` from a shell loop.
# Usage: examples/batch.sh [OUT_DIR]     (run from the repository root)
# Each line of PAIRS is "source target"; the map of a pair goes to OUT_DIR/<src>__<tgt>.txt.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-batch_out}
mkdir -p "$out"
pairs=$(cat <<PAIRS
$here/a.off $here/b.off
$here/b.off $here/a.off
$here/a.off $here/a.off
PAIRS
)
fail=0
while read -r src tgt; do
  name="$(basename "${src%.*}")__$(basename "${tgt%.*}")"
  if sfop match "$src" "$tgt" -o "$out/$name.txt" --quiet; then
    echo "ok   $name"
  else
    echo "FAIL $name" >&2
    fail=1
  fi
done <<< "$pairs"
exit $fail
