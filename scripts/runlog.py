#! A run's JSON-lines logs as the learner wrote them, for the scripts that read them
#! (`soak.sh`, `kill-learner.sh`): split where a restarted learner began its own lines.
import json


def by_incarnation(path):
    """The lines of `path` (metrics.jsonl, evals.jsonl) as one list of dicts per learner
    incarnation, oldest first: a new incarnation's `time_s` starts again from 0. The lines carry
    no incarnation, so a learner killed before its log passed the next one's first `time_s`
    (a kill within the first metrics interval, 5 s) is not told apart from its successor."""
    out, last = [], float("inf")
    for line in open(path):
        if not line.strip():
            continue
        m = json.loads(line)
        if m["time_s"] < last:
            out.append([])
        last = m["time_s"]
        out[-1].append(m)
    return out
