#!/usr/bin/env python3
"""The engine's roofline (docs/performance.md, "Roofline"): FLOPs per request counted from each model's config,
per part of the forward pass, and the GFLOP/s a whole request reaches at batch 1, 8 and 32 in fp32 and bf16,
against the best fp32 and bf16 matrix products measured in the same process (bench_engine).

  python3 scripts/roofline.py [--build build] [--repetitions 3] [--update docs/performance.md]

One bench_engine process per model, one engine thread, repetitions interleaved at random so that fp32, bf16 and
the products share the machine's state; every figure is the median over the repetitions, rates per second of the
thread's CPU time (on a shared machine the wall clock also counts the other processes' turns). --update replaces
the table between the roofline markers of that file; without it the table goes to stdout.
"""
import argparse
import datetime
import json
import os
import re
import subprocess
import sys

MODELS = [  # name in the table, bench_engine environment
    ("shipped policy (`conv64`, models/default.safetensors)", {"LIT_BENCH_CHECKPOINT": "models/default.safetensors"}),
    ("`small`", {"LIT_BENCH_CONFIG": "configs/models/small.yaml"}),
    ("`conv64x8` (premise)", {"LIT_BENCH_CONFIG": "configs/models/conv64x8.yaml"}),
]
PARTS = ["stem", "backbone", "interface", "expert", "attention"]
BATCHES = [1, 8, 32]
BEGIN, END = "<!-- roofline: begin (scripts/roofline.py) -->", "<!-- roofline: end -->"


def run_bench(binary, env_extra, repetitions):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", **env_extra)
    cmd = [binary, "--benchmark_filter=BM_Parts|BM_DnnlGemm|BM_DnnlPeak|BM_EigenGemm/(1|8|32)/",
           f"--benchmark_repetitions={repetitions}", "--benchmark_enable_random_interleaving=true",
           "--benchmark_report_aggregates_only=true", "--benchmark_min_time=0.2", "--benchmark_format=json"]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    medians = {}
    for b in json.loads(out)["benchmarks"]:
        if b.get("aggregate_name") == "median" or (repetitions == 1 and b["run_type"] == "iteration"):
            medians[b["run_name"]] = b
    return medians


def cpu_rate(b):
    """GFLOP/s per second of CPU time, whichever clock the benchmark's own counter used."""
    rate = b["GFLOPs"]
    if b["run_name"].endswith("/real_time"):
        rate *= b["real_time"] / b["cpu_time"]
    return rate


def best(medians, pattern):
    rows = [(cpu_rate(b), name) for name, b in medians.items() if re.search(pattern, name)]
    return max(rows) if rows else (float("nan"), "none")


def table(results):
    lines = []
    for name, medians in results:
        bf16_peak, bf16_at = best(medians, r"DnnlGemm<true>|DnnlPeak<true>")
        fp32_peak, fp32_at = best(medians, r"DnnlGemm<false>|DnnlPeak<false>|EigenGemm")
        parts = medians["BM_Parts/0/1"]
        gflop = parts["GFLOP_per_request"]
        part_gflop = [parts[p + "_GFLOP_per_request"] for p in PARTS]
        lines.append(f"**{name}**: {gflop:.3f} GFLOP per request = "
                     + " + ".join(f"{p} {g:.3f}" for p, g in zip(PARTS, part_gflop))
                     + f"; best products in this run: bf16 {bf16_peak:.0f} GFLOP/s (`{bf16_at}`), "
                     f"fp32 {fp32_peak:.0f} GFLOP/s (`{fp32_at}`).")
        lines.append("")
        lines.append("| precision | batch | ms per request | GFLOP/s | of best bf16 product | "
                     + " | ".join(PARTS) + " | other |")
        lines.append("|---|---|---|---|---|" + "---|" * len(PARTS) + "---|")
        for precision, label in ((0, "fp32"), (1, "bf16")):
            for B in BATCHES:
                b = medians[f"BM_Parts/{precision}/{B}"]
                total_ms = b["cpu_time"]  # ms per batch (the benchmark's unit)
                rate = b["GFLOPs"]
                cells = []
                for p in PARTS:
                    share = 100 * b[p + "_ms"] / total_ms
                    cells.append(f"{b[p + '_GFLOPs']:.0f} ({share:.0f}%)")
                other = 100 - sum(100 * b[p + "_ms"] / total_ms for p in PARTS)  # preprocessing, the pass's glue
                lines.append(f"| {label} | {B} | {total_ms / B:.3f} | {rate:.0f} | {100 * rate / bf16_peak:.0f}% | "
                             + " | ".join(cells) + f" | {other:.0f}% |")
        lines.append("")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build", help="build directory holding bench/bench_engine")
    ap.add_argument("--repetitions", type=int, default=3)
    ap.add_argument("--update", help="markdown file whose roofline table is replaced")
    args = ap.parse_args()
    binary = os.path.join(args.build, "bench", "bench_engine")
    if not os.access(binary, os.X_OK):
        sys.exit(f"{binary}: not built (cmake -DLIT_BUILD_BENCH=ON, ninja bench_engine)")
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg()[0]
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    results = [(name, run_bench(binary, env, args.repetitions)) for name, env in MODELS]
    body = (f"Measured {started} on {cpu}, {os.cpu_count()} cores (load average {load:.1f} at the start), "
            f"one engine thread, medians of {args.repetitions} interleaved repetitions; a part's cell is its "
            "GFLOP/s (its share of the request's time); other: preprocessing and what lies between the parts.\n\n" + table(results))
    if not args.update:
        print(body)
        return
    text = open(args.update).read()
    if BEGIN not in text or END not in text:
        sys.exit(f"{args.update}: no roofline markers ({BEGIN} ... {END})")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    open(args.update, "w").write(head + BEGIN + "\n" + body + END + tail)
    print(f"updated {args.update}")


if __name__ == "__main__":
    main()
