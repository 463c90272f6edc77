#!/usr/bin/env python3
#! Lists every `unsafe` block, fn, impl and trait in the workspace's Rust files (not vendor/)
#! with its SAFETY comment, and fails if one has none within the 12 lines above it.
#! `--markdown` prints the list as the table docs/reliability.md carries ("Unsafe code").
import re
import subprocess
import sys

rows, bad = [], []
for f in subprocess.check_output(["git", "ls-files", "*.rs"], text=True).split():
    if f.startswith(("vendor/", "third_party/")):
        continue
    lines = open(f, encoding="utf-8").read().split("\n")
    for i, line in enumerate(lines):
        s = line.strip()
        if s.startswith("//") or "unsafe_op_in_unsafe_fn" in line:
            continue
        if not re.search(r"\bunsafe\s*(\{|fn\b|impl\b|trait\b)", line):
            continue
        ctx = lines[max(0, i - 12): i + 1]
        why = next(
            (c.strip() for c in reversed(ctx) if "SAFETY" in c or "# Safety" in c), None
        )
        if why is None:
            bad.append(f"{f}:{i + 1}: {s}")
        rows.append((f, i + 1, (why or "").lstrip("/ ").replace("|", "\\|")))

if "--markdown" in sys.argv:
    print("| File | Line | Why it is sound (its SAFETY comment, first line) |")
    print("|---|---|---|")
    for f, n, why in rows:
        print(f"| `{f}` | {n} | {why} |")
else:
    print(f"{len(rows)} unsafe sites, {len(bad)} without a SAFETY comment")
if bad:
    print("\n".join(bad), file=sys.stderr)
    sys.exit(1)
