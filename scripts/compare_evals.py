#!/usr/bin/env python3
"""Paired comparison of two evaluations of the same episodes (lit-sim eval PREFIX.jsonl records).

  scripts/compare_evals.py A.jsonl B.jsonl
  scripts/compare_evals.py A_s0.jsonl,A_s1.jsonl B_s0.jsonl,B_s1.jsonl   # each side pooled over records
  scripts/compare_evals.py A_s0.jsonl,A_s1.jsonl                         # one side: its figures only

Episodes are matched on (id, seed); the two runs must share their episode list (the jobs hashes in the
settings lines). Prints successes per suite and per task for both with 95% Wilson intervals, the discordant
pairs (episodes only A or only B completes) and the exact two-sided McNemar p-value (binomial test on the
discordant pairs). A record's warnings (a spent report seed evaluated again) are printed first.
"""
import json
import math
import sys


def load(paths):
    """(sorted jobs hashes, {(id, seed): outcome}) of one side: comma-separated records pooled."""
    hashes, episodes = [], {}
    for path in paths.split(","):
        with open(path) as f:
            head = json.loads(f.readline())
            for w in head.get("warnings", []):
                print("WARNING (%s): %s" % (path, w))
            hashes.append(head["settings"].get("jobs_hash"))
            for line in f:
                r = json.loads(line)
                if (r["id"], r["seed"]) in episodes:
                    sys.exit("compare_evals: episode %s seed %s is in two records of %s" % (r["id"], r["seed"], paths))
                episodes[(r["id"], r["seed"])] = r
    return sorted(hashes), episodes


def wilson(k, n, z=1.96):
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def mcnemar_exact(b, c):
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(0, min(b, c) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def rate(run, keys):
    k = sum(run[key]["success"] for key in keys)
    lo, hi = wilson(k, len(keys))
    return "%d/%d %.1f%% [%.0f, %.0f]" % (k, len(keys), 100 * k / len(keys), 100 * lo, 100 * hi)


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    runs = [load(p) for p in sys.argv[1:]]
    a = runs[0][1]
    if len(runs) == 2 and (runs[0][0] != runs[1][0] or a.keys() != runs[1][1].keys()):
        sys.exit("compare_evals: the two runs do not hold the same episodes (jobs hashes %s vs %s)"
                 % (runs[0][0], runs[1][0]))
    names = ["A", "B"][: len(runs)]
    for field in ("suite", "task"):
        groups = sorted({r[field] for r in a.values()})
        print(("%-34s" + " %24s" * len(runs)) % (field, *names))
        for g in groups + (["all"] if field == "suite" else []):
            keys = [k for k in a if g == "all" or a[k][field] == g]
            print(("%-34s" + " %24s" * len(runs)) % (g, *(rate(run, keys) for _, run in runs)))
    if len(runs) == 2:
        b = runs[1][1]
        only_a = sum(a[k]["success"] and not b[k]["success"] for k in a)
        only_b = sum(b[k]["success"] and not a[k]["success"] for k in a)
        print("only A: %d, only B: %d, exact McNemar p = %.3g" % (only_a, only_b, mcnemar_exact(only_a, only_b)))


if __name__ == "__main__":
    main()
