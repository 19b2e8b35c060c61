"""Write the benchmark tables of README.md and docs/*.md from benchmarks/results/*.json.

    python benchmarks/tables.py [--check]

Every block between ``<!-- results:NAME[,NAME...] -->`` and ``<!-- /results -->`` is
replaced by one table of the groups of those results files, followed by the command,
commit, date and machine of each. ``--check`` changes nothing and exits 1 when a
block is out of date. A block whose results file is missing is left as it is.
"""

import argparse
import glob
import json
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import harness  # noqa: E402

BLOCK = re.compile(r"(<!-- results:([\w,.-]+) -->\n)(.*?)(<!-- /results -->)", re.S)


def table(names):
    """The markdown of one block: the rows of every named results file, then their stamps."""
    rows, stamps = [], []
    for name in names:
        with open(os.path.join(HERE, "results", name + ".json")) as fh:
            res = json.load(fh)
        if "columns" in res:  # a table of its own (harness.Table); tables after it add their rows
            cells = ["" if c is None else str(c) for c in res["columns"]]
            rows = rows or ["| " + " | ".join(cells) + " |", "|" + "---|" * len(cells)]
            rows += ["| " + " | ".join("" if c is None else str(c) for c in r) + " |" for r in res["rows"]]
        else:  # groups of pairs (harness.write_results)
            rows = rows or list(harness.GROUPS_HEADER)
            rows += harness.group_rows(res["groups"])
        m = res["meta"]
        stamps.append(f"- `{m['command']}` at `{m['commit']}`, {m['date']}, {m['machine']}")
    return "\n".join(rows) + "\n\n" + "\n".join(stamps) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report blocks that are out of date")
    args = ap.parse_args()
    stale, missing = [], []

    def block(m):
        names = m.group(2).split(",")
        absent = [n for n in names if not os.path.exists(os.path.join(HERE, "results", n + ".json"))]
        if absent:
            missing.extend(absent)
            return m.group(0)  # left as it is
        return m.group(1) + table(names) + m.group(4)

    for path in [os.path.join(ROOT, "README.md"), *sorted(glob.glob(os.path.join(ROOT, "docs", "*.md")))]:
        with open(path) as fh:
            text = fh.read()
        new = BLOCK.sub(block, text)
        if new != text:
            stale.append(os.path.relpath(path, ROOT))
            if not args.check:
                with open(path, "w") as fh:
                    fh.write(new)
    for p in stale:
        print(("out of date: " if args.check else "written: ") + p)
    for n in sorted(set(missing)):
        print(f"no results file benchmarks/results/{n}.json: its tables are left as they are")
    sys.exit(1 if (args.check and stale) or missing else 0)


if __name__ == "__main__":
    main()
