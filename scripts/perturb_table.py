#!/usr/bin/env python3
"""A policy's perturbation figures beside the paper's experiment's, on the same instances (Markdown).

  scripts/perturb_table.py NAME=A_0of4.jsonl,A_2of4.jsonl [NAME2=...] [--experiment docs/eval/experiment]

Each NAME is a policy's lit-sim records over configs/sim_perturb.json (any shards, pooled). Prints, per
perturbation dimension and level, each policy's successes/instances with its 95% Wilson interval, and beside them
the experiment's `lit`, `baseline` (mean over their seeds) and `lit_no_stage1_no_pose` on the instances every
named policy ran (their count is printed); Overall = the unweighted mean of the seven dimensions (the paper's).
"""
import glob
import json
import os
import sys

from experiment_report import DIMENSIONS, wilson

EXPERIMENT = ["lit", "baseline", "lit_no_stage1_no_pose"]


def pooled(paths):
    """{instance id: outcome}; a record's warnings are printed"""
    out = {}
    for path in paths.split(","):
        with open(path) as f:
            for w in json.loads(f.readline()).get("warnings", []):
                print("WARNING (%s): %s" % (path, w), file=sys.stderr)
            for r in map(json.loads, f):
                out[r["id"]] = r
    return out


def experiment_runs(eval_dir):
    """{variant: [ {id: outcome} per seed ]} of the experiment's perturbation records"""
    runs = {}
    for v in EXPERIMENT:
        for seed_prefix in sorted(set(p.rsplit("_perturb", 1)[0] for p in glob.glob(os.path.join(eval_dir, v + "_s*_perturb*.jsonl")))):
            if os.path.basename(seed_prefix).rsplit("_s", 1)[0] != v:
                continue
            runs.setdefault(v, []).append(pooled(",".join(sorted(glob.glob(seed_prefix + "_perturb*.jsonl")))))
    return runs


def main():
    args, eval_dir = sys.argv[1:], "docs/eval/experiment"
    if "--experiment" in args:
        i = args.index("--experiment")
        eval_dir = args[i + 1]
        del args[i : i + 2]
    if not args or not all("=" in a for a in args):
        sys.exit(__doc__)
    named = {a.split("=", 1)[0]: pooled(a.split("=", 1)[1]) for a in args}
    exp = experiment_runs(eval_dir)
    ids = set.intersection(*(set(r) for r in named.values()))
    for v, seeds in exp.items():
        ids &= set.intersection(*(set(s) for s in seeds))
    ref = next(iter(named.values()))

    def rate(run, keep):
        keys = [i for i in ids if keep(ref[i])]
        if not keys:
            return None, "-"
        k = sum(run[i]["success"] for i in keys)
        lo, hi = wilson(k, len(keys))
        return k / len(keys), "%.1f (%d/%d) [%.0f, %.0f]" % (100 * k / len(keys), k, len(keys), 100 * lo, 100 * hi)

    def mean_rate(seeds, keep):
        keys = [i for i in ids if keep(ref[i])]
        if not keys:
            return None, "-"
        vals = [sum(s[i]["success"] for i in keys) / len(keys) for s in seeds]
        return sum(vals) / len(vals), "%.1f" % (100 * sum(vals) / len(vals))

    print("%d instances every policy ran; experiment seeds: %s\n" % (len(ids), ", ".join("%s %d" % (v, len(s)) for v, s in exp.items())))
    cols = list(named) + ["%s (%d seeds)" % (v, len(exp[v])) if len(exp[v]) > 1 else v for v in exp]
    print("| dimension | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    overall = {c: [] for c in cols}
    for d in DIMENSIONS:
        cells = []
        for c, run in zip(cols, list(named.values()) + list(exp.values())):
            value, text = (rate if isinstance(run, dict) else mean_rate)(run, lambda r: r["dimension"] == d)
            if value is not None:
                overall[c].append(value)
            cells.append(text)
        print("| %s | %s |" % (d, " | ".join(cells)))
    label = "**Overall**" if all(len(v) == len(DIMENSIONS) for v in overall.values()) else "mean of the dimensions present"
    print("| %s | " % label + " | ".join("**%.1f**" % (100 * sum(v) / len(v)) for v in overall.values()) + " |")
    for name, run in named.items():
        print("\n%s per level:\n" % name)
        print("| dimension | L1 | L2 | L3 | L4 | L5 |\n|---|---|---|---|---|---|")
        for d in DIMENSIONS:
            print("| %s | %s |" % (d, " | ".join(rate(run, lambda r, d=d, l=l: r["dimension"] == d and r["level"] == l)[1]
                                                 for l in range(1, 6))))


if __name__ == "__main__":
    main()
