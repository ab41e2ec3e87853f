#!/usr/bin/env python3
"""Mean training loss per 100 steps of each run's train_log.jsonl (the loss is logged every 10 steps).
  docs/eval/trainspeed/loss_table.py runs/trainspeed/loss_fp32_s0 runs/trainspeed/loss_bf16_s0 ..."""
import json
import sys

print("| run | " + " | ".join(f"steps {a + 1}-{a + 100}" for a in range(0, 400, 100)) + " |")
print("|---|" + "---|" * 4)
for run in sys.argv[1:]:
    rows = [json.loads(line) for line in open(f"{run}/train_log.jsonl") if '"loss"' in line]
    means = []
    for a in range(0, 400, 100):
        xs = [r["loss"] for r in rows if a < r["step"] <= a + 100]
        means.append(f"{sum(xs) / len(xs):.4f}" if xs else "-")
    print(f"| {run.rstrip('/').split('/')[-1]} | " + " | ".join(means) + " |")
