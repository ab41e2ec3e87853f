#!/usr/bin/env python3
"""Paired comparison of two evaluations of the same episodes (lit-sim eval PREFIX.jsonl records).

  scripts/compare_evals.py A.jsonl B.jsonl
  scripts/compare_evals.py A1.jsonl,A2.jsonl B1.jsonl,B2.jsonl     # several runs pooled per side, in pairs

Episodes are matched on (id, seed); each pair of runs must share its episode list (the jobs hash in the
settings line). Prints successes per suite for both, the discordant pairs (episodes only A or only B
completes) and the exact two-sided McNemar p-value (binomial test on the discordant pairs).
"""
import json
import math
import sys


def load(path):
    with open(path) as f:
        settings = json.loads(f.readline())["settings"]
        episodes = {}
        for line in f:
            r = json.loads(line)
            episodes[(r["id"], r["seed"])] = r
    return settings, episodes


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


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    paths_a, paths_b = sys.argv[1].split(","), sys.argv[2].split(",")
    if len(paths_a) != len(paths_b):
        sys.exit("compare_evals: %d runs against %d" % (len(paths_a), len(paths_b)))
    a, b = {}, {}
    for path_a, path_b in zip(paths_a, paths_b):
        (sa, ea), (sb, eb) = load(path_a), load(path_b)
        if sa.get("jobs_hash") != sb.get("jobs_hash") or ea.keys() != eb.keys():
            sys.exit("compare_evals: %s and %s do not hold the same episodes (jobs hash %s vs %s)"
                     % (path_a, path_b, sa.get("jobs_hash"), sb.get("jobs_hash")))
        if a.keys() & ea.keys():
            sys.exit("compare_evals: %s repeats episodes of an earlier run" % path_a)
        a.update(ea), b.update(eb)
    suites = sorted({r["suite"] for r in a.values()})
    print("%-8s %22s %22s" % ("suite", "A", "B"))
    for suite in suites + ["all"]:
        keys = [k for k in a if suite == "all" or a[k]["suite"] == suite]
        row = []
        for run in (a, b):
            k = sum(run[key]["success"] for key in keys)
            lo, hi = wilson(k, len(keys))
            row.append("%d/%d %.1f%% [%.0f, %.0f]" % (k, len(keys), 100 * k / len(keys), 100 * lo, 100 * hi))
        print("%-8s %22s %22s" % (suite, *row))
    only_a = sum(a[k]["success"] and not b[k]["success"] for k in a)
    only_b = sum(b[k]["success"] and not a[k]["success"] for k in a)
    print("only A: %d, only B: %d, exact McNemar p = %.3g" % (only_a, only_b, mcnemar_exact(only_a, only_b)))


if __name__ == "__main__":
    main()
