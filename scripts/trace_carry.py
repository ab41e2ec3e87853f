#!/usr/bin/env python3
"""Where a traced episode carried an object against its target (lit-sim eval-local --videos N writes the traces).

For each PREFIX_<id>_<task>.csv of the given tasks: the objects ever lifted (2 cm above where they rested), how
many steps OBJECT was lifted, the closest OBJECT came to TARGET (centre to centre, in the table plane) while
lifted, and where it ended. A goal counts OBJECT on TARGET within the target's tolerance (a cube: 0.8 x its
half-side, 1.6 cm), so the closest approach says whether a failure was aim or something else.

  scripts/trace_carry.py PREFIX --task goal_stack_red_on_blue --object red_cube --target blue_cube
"""
import argparse
import csv
import glob
import json
import math
import os

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("prefix", help="the --out PREFIX of the evaluation (its .jsonl and traces)")
ap.add_argument("--task", required=True)
ap.add_argument("--object", required=True)
ap.add_argument("--target", required=True)
a = ap.parse_args()

outcomes = {}
with open(a.prefix + ".jsonl") as f:
    for line in f:
        r = json.loads(line)
        if "id" in r:
            outcomes[r["id"]] = r
print(f"| id | outcome | raised (2 cm over rest) | steps {a.object} lifted | closest {a.object} -> {a.target} while lifted, cm |"
      f" end: distance cm, height cm |")
print("|---|---|---|---|---|---|")


def episode_of(path):  # PREFIX_<id>_<task>.csv -> id
    return int(os.path.basename(path)[len(os.path.basename(a.prefix)) + 1:].split("_")[0])


for path in sorted(glob.glob(f"{a.prefix}_*_{a.task}.csv"), key=episode_of):
    episode = episode_of(path)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    objects = [k[:-2] for k in rows[0] if k.endswith("_z") and k[:-2] + "_x" in rows[0] and not k.startswith("a_")]
    rest = {o: float(rows[0][o + "_z"]) for o in objects}
    lifted = [o for o in objects if max(float(r[o + "_z"]) for r in rows) > rest[o] + 0.02]
    carried = [r for r in rows if float(r[a.object + "_z"]) > rest[a.object] + 0.02]

    def apart(r):
        return math.hypot(float(r[a.object + "_x"]) - float(r[a.target + "_x"]),
                          float(r[a.object + "_y"]) - float(r[a.target + "_y"]))

    closest = f"{100 * min(map(apart, carried)):.1f}" if carried else "never lifted"
    o = outcomes.get(episode, {})
    outcome = "success" if o.get("success") else o.get("failure", "?")
    print(f"| {episode} | {outcome} | {', '.join(lifted)} | {len(carried)} | {closest} | "
          f"{100 * apart(rows[-1]):.1f}, {100 * float(rows[-1][a.object + '_z']):.1f} |")
