#!/usr/bin/env python3
"""Tables and plots of the paper's experiment (scripts/experiment.sh; protocol in configs/eval/protocol.md).

  scripts/experiment_report.py [EVAL_DIR] [RUN_DIR] [OUT_PREFIX]
  (defaults docs/eval/experiment runs/experiment docs/experiment)

Reads EVAL_DIR/V_sS_indist.jsonl and EVAL_DIR/V_sS_perturb_*.jsonl (lit-sim records, every half of the manifest
that ran) and RUN_DIR/V_sS/train_log.jsonl, and writes OUT_PREFIX.md (Table II: in-distribution and per
perturbation dimension, baseline vs LIT, mean and min-max over seeds, the difference with a paired bootstrap 95%
interval; Table III: each ablation's Overall and its change from LIT), OUT_PREFIX_levels.png (success per
perturbation level) and OUT_PREFIX_curves.png (Fig. 6: Stage-1 action loss, Stage-2 pose loss, action loss per
visual training step). Overall is the unweighted mean of the seven dimensions (the paper's definition). Only
episodes every compared policy ran are compared; the counts are printed with each figure.
"""
import glob
import json
import math
import os
import random
import re
import sys

DIMENSIONS = ["camera", "robot_init", "language", "lighting", "background", "sensor_noise", "layout"]
ABLATIONS = ["lit_no_stage1", "lit_no_pose", "lit_direct_visual", "lit_no_stage1_no_pose", "la4vla", "baseline_pose"]
RESAMPLES = 10000


def records(path):
    """{id: outcome} of one lit-sim record."""
    with open(path) as f:
        f.readline()  # settings
        return {r["id"]: r for r in map(json.loads, f) if r}


def wilson(k, n, z=1.96):
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def load_runs(eval_dir):
    """{variant: {seed: {"indist": {id: r}, "perturb": {id: r}}}}"""
    runs = {}
    for path in sorted(glob.glob(os.path.join(eval_dir, "*_s*_*.jsonl"))):
        m = re.match(r"(.+)_s(\d+)_(indist|perturb)(_[A-Za-z0-9]+)?\.jsonl$", os.path.basename(path))
        if not m:
            continue
        variant, seed, kind = m.group(1), int(m.group(2)), m.group(3)
        runs.setdefault(variant, {}).setdefault(seed, {"indist": {}, "perturb": {}})[kind].update(records(path))
    return runs


def per_episode(runs, variant, kind, ids):
    """each episode's success averaged over the variant's seeds"""
    seeds = runs[variant]
    return {i: sum(seeds[s][kind][i]["success"] for s in seeds) / len(seeds) for i in ids}


def common_ids(runs, variants, kind):
    sets = [set(runs[v][s][kind]) for v in variants for s in runs[v]]
    return sorted(set.intersection(*sets)) if sets else []


def rate(outcomes, ids):
    return sum(outcomes[i]["success"] for i in ids) / len(ids) if ids else float("nan")


def by_dimension(outcomes, ids):
    groups = {}
    for i in ids:
        groups.setdefault(outcomes[i]["dimension"], []).append(i)
    return groups


def overall(success, groups):
    """unweighted mean over the dimensions of the mean success in each"""
    dims = [d for d in DIMENSIONS if d in groups]
    return sum(sum(success[i] for i in groups[d]) / len(groups[d]) for d in dims) / len(dims)


def bootstrap_diff(a, b, groups, rng):
    """95% interval of mean(a) - mean(b) per group and of the Overall, resampling episodes within each group"""
    diffs = {g: [] for g in groups}
    overall_diffs = []
    for _ in range(RESAMPLES):
        means = {}
        for g, ids in groups.items():
            sample = [ids[rng.randrange(len(ids))] for _ in ids]
            means[g] = sum(a[i] - b[i] for i in sample) / len(sample)
            diffs[g].append(means[g])
        dims = [g for g in groups if g in DIMENSIONS]
        if dims:
            overall_diffs.append(sum(means[g] for g in dims) / len(dims))
    def interval(v):
        v = sorted(v)
        return v[int(0.025 * len(v))], v[int(0.975 * len(v)) - 1]
    return {g: interval(v) for g, v in diffs.items()}, (interval(overall_diffs) if overall_diffs else None)


def spread(runs, variant, kind, ids, dimension=None):
    """mean and (min, max) over seeds of the success rate on ids (of one dimension)"""
    vals = []
    for s in runs[variant].values():
        sel = [i for i in ids if dimension is None or s[kind][i]["dimension"] == dimension]
        vals.append(rate(s[kind], sel))
    return sum(vals) / len(vals), min(vals), max(vals)


def pct(x):
    return f"{100 * x + 0.0:.1f}"  # + 0.0: no "-0.0"


def cell(runs, variant, kind, ids, dimension=None):
    mean, lo, hi = spread(runs, variant, kind, ids, dimension)
    n_seeds = len(runs[variant])
    if n_seeds == 1:
        seed = next(iter(runs[variant].values()))
        sel = [i for i in ids if dimension is None or seed[kind][i]["dimension"] == dimension]
        k = sum(seed[kind][i]["success"] for i in sel)
        wl, wh = wilson(k, len(sel))
        return f"{pct(mean)} ({k}/{len(sel)}) [{pct(wl)}, {pct(wh)}]"
    return f"{pct(mean)} ({pct(lo)}-{pct(hi)}, {n_seeds} seeds)"


def table_two(runs, rng):
    lines = []
    if "lit" not in runs or "baseline" not in runs:
        return ["Table II needs both `lit` and `baseline` records."]
    pair = ["baseline", "lit"]
    ind = common_ids(runs, pair, "indist")
    per = common_ids(runs, pair, "perturb")
    seeds = {v: sorted(runs[v]) for v in pair}
    lines.append(f"Seeds: baseline {seeds['baseline']}, LIT {seeds['lit']}; {len(ind)} in-distribution episodes, "
                 f"{len(per)} perturbation instances, each policy on the same ones.")
    lines.append("")
    lines.append("| | baseline | LIT | LIT - baseline [95% paired bootstrap] |")
    lines.append("|---|---|---|---|")
    if ind:
        a, b = per_episode(runs, "lit", "indist", ind), per_episode(runs, "baseline", "indist", ind)
        groups = {"in distribution": ind}
        for i in ind:
            groups.setdefault(next(iter(runs["lit"].values()))["indist"][i]["suite"], []).append(i)
        ci, _ = bootstrap_diff(a, b, groups, rng)
        for g in ["in distribution", "spatial", "object", "goal", "long"]:
            if g not in groups:
                continue
            d = sum(a[i] - b[i] for i in groups[g]) / len(groups[g])
            suite = None if g == "in distribution" else g
            sel = groups[g]
            lines.append(f"| {'**' + g + '**' if suite is None else g} | {cell(runs, 'baseline', 'indist', sel)} | "
                         f"{cell(runs, 'lit', 'indist', sel)} | {d * 100:+.1f} [{ci[g][0] * 100:+.1f}, {ci[g][1] * 100:+.1f}] |")
    if per:
        first = next(iter(runs["lit"].values()))["perturb"]
        groups = by_dimension(first, per)
        a, b = per_episode(runs, "lit", "perturb", per), per_episode(runs, "baseline", "perturb", per)
        ci, ci_overall = bootstrap_diff(a, b, groups, rng)
        for d in DIMENSIONS:
            if d not in groups:
                continue
            diff = sum(a[i] - b[i] for i in groups[d]) / len(groups[d])
            lines.append(f"| {d} | {cell(runs, 'baseline', 'perturb', per, d)} | {cell(runs, 'lit', 'perturb', per, d)} | "
                         f"{diff * 100:+.1f} [{ci[d][0] * 100:+.1f}, {ci[d][1] * 100:+.1f}] |")
        oa, ob = overall(a, groups), overall(b, groups)
        lines.append(f"| **Overall** (mean of the dimensions) | {pct(ob)} | {pct(oa)} | {(oa - ob) * 100:+.1f} "
                     f"[{ci_overall[0] * 100:+.1f}, {ci_overall[1] * 100:+.1f}] |")
    return lines


def table_three(runs, rng):
    present = [v for v in ABLATIONS if v in runs]
    if "lit" not in runs or not present:
        return ["Table III: no ablation has records yet."]
    lines = ["| variant | in distribution | change from LIT (in distribution) | Overall | change from LIT (Overall) "
             "[95% paired bootstrap] | instances |",
             "|---|---|---|---|---|---|"]
    for v in ["lit"] + present:
        ind = common_ids(runs, ["lit", v], "indist")
        # in distribution: the variant's seeds' mean minus LIT's, on the same episodes
        id_change = ""
        if ind and v != "lit":
            id_change = f"{(spread(runs, v, 'indist', ind)[0] - spread(runs, 'lit', 'indist', ind)[0]) * 100:+.1f}"
        per = common_ids(runs, ["lit", v], "perturb")
        ov = "n/a"
        change = ""
        if per:
            groups = by_dimension(next(iter(runs["lit"].values()))["perturb"], per)
            a, b = per_episode(runs, v, "perturb", per), per_episode(runs, "lit", "perturb", per)
            o_v, o_lit = overall(a, groups), overall(b, groups)
            ov = pct(o_v)
            if v != "lit":
                _, ci = bootstrap_diff(a, b, groups, rng)
                change = f"{(o_v - o_lit) * 100:+.1f} [{ci[0] * 100:+.1f}, {ci[1] * 100:+.1f}]"
        lines.append(f"| {v} | {cell(runs, v, 'indist', ind) if ind else 'n/a'} | {id_change} | {ov} | {change} | {len(per)} |")
    return lines


def plot_levels(runs, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    # the variants with perturbation records (an ablation evaluated in distribution only is left out)
    variants = [v for v in ["baseline", "lit"] + ABLATIONS if v in runs and any(r["perturb"] for r in runs[v].values())]
    per = common_ids(runs, variants, "perturb")
    if not per:
        return False
    fig, axes = plt.subplots(1, len(DIMENSIONS) + 1, figsize=(3 * (len(DIMENSIONS) + 1), 3), sharey=True)
    first = next(iter(runs[variants[0]].values()))["perturb"]
    for v in variants:
        s = per_episode(runs, v, "perturb", per)
        for ax, d in zip(axes, DIMENSIONS + ["all"]):
            xs, ys = [], []
            for level in range(1, 6):
                ids = [i for i in per if first[i]["level"] == level and (d == "all" or first[i]["dimension"] == d)]
                if ids:
                    xs.append(level), ys.append(100 * sum(s[i] for i in ids) / len(ids))
            ax.plot(xs, ys, marker="o", label=v, linewidth=2 if v in ("lit", "baseline") else 1)
            ax.set_title(d if d != "all" else "all dimensions", fontsize=9)
            ax.set_xticks(range(1, 6))
            ax.set_xlabel("level")
    axes[0].set_ylabel("success %")
    axes[-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    return True


def plot_curves(run_dir, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    logs = {}
    for path in sorted(glob.glob(os.path.join(run_dir, "*_s*", "train_log.jsonl"))):
        with open(path) as f:
            logs[os.path.basename(os.path.dirname(path))] = [json.loads(l) for l in f if l.strip()]
    if not logs:
        return False
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for name, rows in logs.items():
        s1 = [r for r in rows if r["stage"] == "stage1"]
        if s1 and name.startswith("lit_s"):
            axes[0].plot([r["stage_step"] for r in s1], [r["action_loss"] for r in s1], label=name)
        pose = [r for r in rows if "pose_loss" in r and r["stage"] != "stage1"]
        if pose:
            axes[1].plot([r["stage_step"] for r in pose], [r["pose_loss"] for r in pose], label=name)
        # visual training steps: every step of a single-stage variant, Stage 2's of a two-stage one
        visual = [r for r in rows if r["stage"] != "stage1"]
        if name.startswith(("lit_s", "baseline_s")):
            axes[2].plot([r["stage_step"] for r in visual], [r["action_loss"] for r in visual], label=name)
    for ax, title in zip(axes, ["Stage 1 action loss (LIT)", "Stage 2 pose loss", "action loss per visual training step"]):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("step")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    return True


def main():
    eval_dir = sys.argv[1] if len(sys.argv) > 1 else "docs/eval/experiment"
    run_dir = sys.argv[2] if len(sys.argv) > 2 else "runs/experiment"
    out = sys.argv[3] if len(sys.argv) > 3 else "docs/experiment"
    runs = load_runs(eval_dir)
    rng = random.Random(0)
    md = ["# The paper's experiment: measured tables (scripts/experiment_report.py)", "",
          "## Table II: baseline vs LIT (success %, in distribution and per perturbation dimension)", ""]
    md += table_two(runs, rng)
    md += ["", "## Table III: ablations", ""] + table_three(runs, rng)
    if plot_levels(runs, out + "_levels.png"):
        md += ["", f"Success per perturbation level: `{os.path.basename(out)}_levels.png`."]
    if plot_curves(run_dir, out + "_curves.png"):
        md += [f"Training curves (Fig. 6): `{os.path.basename(out)}_curves.png`."]
    with open(out + ".md", "w") as f:
        f.write("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
