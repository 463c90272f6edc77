#! What the generated reports share (scripts/lidar-report.py, scripts/pointpairs-report.py):
#! writing a report atomically, or with --check only comparing it with what is on disk.
import os
import sys


def write_or_check(path, text, check, script, root):
    """Write `text` to `path` atomically; with `check`, exit 1 if the file differs instead."""
    if check:
        try:
            with open(path) as f:
                stale = f.read() != text
        except OSError:
            stale = True
        if stale:
            sys.exit(f"{os.path.relpath(path, root)} is stale: run {script}")
        return
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)
