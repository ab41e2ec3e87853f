#!/usr/bin/env python3
"""Manifest instance ids in an order balanced across dimensions, for `lit-sim eval-local --ids`.

  scripts/perturb_order.py a|b [--skip-mod4 0]

configs/sim_perturb.json lists instance id = dimension * 80 + (level - 1) * 16 + task, so any stretch of it in
id order is one dimension. This order cycles the dimension fastest, then the level, then the task (suites
alternating), so that a run cut short has covered every dimension and level about equally. Instances whose
id % 4 is --skip-mod4 (default 0: quarter 0, run on its own) are left out; the rest is dealt alternately into
list a and list b, two runs side by side. Prints the ids comma-separated.
"""
import sys


def order(skip):
    ids = []
    for r in range(80):
        level, k = r % 5, r // 5
        task = (k % 4) * 4 + k // 4
        for d in range(7):
            i = d * 80 + level * 16 + task
            if i % 4 != skip:
                ids.append(i)
    return ids


if __name__ == "__main__":
    if len(sys.argv) not in (2, 4) or sys.argv[1] not in ("a", "b"):
        sys.exit(__doc__)
    skip = int(sys.argv[3]) if len(sys.argv) == 4 else 0
    ids = order(skip)
    print(",".join(map(str, ids[0::2] if sys.argv[1] == "a" else ids[1::2])))
