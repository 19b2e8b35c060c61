#!/usr/bin/env bash
# Match several pairs from a shell script, two ways.
# Usage: examples/batch.sh [OUT_DIR]     (from anywhere; writes OUT_DIR/loop and OUT_DIR/batch)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-batch_out}
mkdir -p "$out/loop" "$out/batch"

# 1. A plain loop over `sfop match`: one process per pair.
fail=0
while read -r src tgt; do
  name="$(basename "${src%.*}")__$(basename "${tgt%.*}")"
  # sfop never overwrites an output without --force: skip finished pairs instead
  if [ -e "$out/loop/$name.txt" ]; then echo "done $name"; continue; fi
  if sfop match "$here/$src" "$here/$tgt" -o "$out/loop/$name.txt" --quiet; then
    echo "ok   $name"
  else
    echo "FAIL $name" >&2
    fail=1
  fi
done <<'PAIRS'
a.off b.off
b.off a.off
PAIRS

# 2. `sfop batch`: the same pairs from a list, 2 processes, spectra cached,
#    resumable (re-running skips finished pairs), summary in summary.jsonl.
printf 'a.off b.off\nb.off a.off\n' > "$here/.pairs.txt"
sfop batch "$here/.pairs.txt" --out "$out/batch" --jobs 2 --cache "$out/cache" || fail=1
rm -f "$here/.pairs.txt"
exit $fail
