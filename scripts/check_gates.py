#!/usr/bin/env python3
"""The premise experiment's backbone gates (configs/eval/protocol.md, "LIT where its premise holds").

Reads a `lit-train pretrain` report and prints, per gate set and objective, the accuracy beside its threshold,
the set's chance (best constant answer) and, with --control, the random-backbone control's accuracy
(`lit-train pretrain --freeze-backbone`). Exits 0 when every gate passes, 1 when one fails, 2 when a gate set is
missing from the report.

  scripts/check_gates.py runs/pretrain_conv64x8/pretrain_report.json [--control CONTROL.json] [--markdown OUT.md]
"""
import argparse
import json
import sys

# set in the report -> the accuracy each of the four objectives needs (%)
GATES = {
    "tasks": {"colour": 90, "left_of": 90, "exists": 90, "where": 80},
    "lighting": {"colour": 70, "left_of": 70, "exists": 70, "where": 70},
    "background": {"colour": 70, "left_of": 70, "exists": 70, "where": 70},
    "camera": {"colour": 70, "left_of": 70, "exists": 70, "where": 70},
    "paraphrase": {"colour": 70, "left_of": 70, "exists": 70, "where": 70},
}


def accuracy(entry):
    """(accuracy %, chance %): classification accuracy, or where's pointing accuracy"""
    if "pointing_accuracy" in entry:
        return 100 * entry["pointing_accuracy"], 100 * entry["chance_pointing_accuracy"]
    return 100 * entry["accuracy"], 100 * entry["chance_accuracy"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("report")
    ap.add_argument("--control", help="the random-backbone control's report")
    ap.add_argument("--markdown", help="also write the table here")
    a = ap.parse_args()
    report = json.load(open(a.report))
    control = json.load(open(a.control)) if a.control else None
    if control is not None and not control.get("backbone_frozen", False):
        sys.exit(f"{a.control}: not a random-backbone control (backbone_frozen is not true)")
    sets = report.get("sets", {})
    missing = [s for s in GATES if s not in sets]
    lines = ["| set | objective | accuracy | gate | chance | random backbone | |", "|---|---|---|---|---|---|---|"]
    failed = 0
    for name, gates in GATES.items():
        if name in missing:
            continue
        for objective, need in gates.items():
            acc, chance = accuracy(sets[name][objective])
            ctl = f"{accuracy(control['sets'][name][objective])[0]:.1f}" if control and name in control.get("sets", {}) else "-"
            ok = acc >= need
            failed += not ok
            lines.append(f"| {name} | {objective} | {acc:.1f} | >= {need} | {chance:.1f} | {ctl} | {'pass' if ok else '**fail**'} |")
    table = "\n".join(lines)
    print(table)
    verdict = (f"missing gate sets: {', '.join(missing)}" if missing
               else "every gate passes" if not failed else f"{failed} gate(s) fail")
    print(verdict)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(table + "\n\n" + verdict + "\n")
    return 2 if missing else 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
