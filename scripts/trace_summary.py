#!/usr/bin/env python3
"""Where a `lit-train train --profile trace.json` run spends its time: every LibTorch op of the traced steps by
self time (its own time, its nested ops taken out), with calls and inclusive time, and the traced wall time.

  scripts/trace_summary.py trace.json [--top 30] [--steps N]   (N: steps the trace covers, for per-step figures)
"""
import argparse
import collections
import json


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trace")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--steps", type=int, default=1)
    a = ap.parse_args()
    raw = json.load(open(a.trace))
    events = [e for e in (raw["traceEvents"] if isinstance(raw, dict) else raw) if e.get("ph") == "X"]
    by_thread = collections.defaultdict(list)
    for e in events:
        by_thread[e.get("tid")].append(e)
    self_us, incl_us, calls = collections.Counter(), collections.Counter(), collections.Counter()
    begin, end = float("inf"), 0.0
    for evs in by_thread.values():
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack = []  # (end time, name) of the enclosing ops
        for e in evs:
            ts, dur = float(e["ts"]), float(e["dur"])
            begin, end = min(begin, ts), max(end, ts + dur)
            while stack and stack[-1][0] <= ts:
                stack.pop()
            if stack:
                self_us[stack[-1][1]] -= dur  # the parent's self time loses this child
            self_us[e["name"]] += dur
            incl_us[e["name"]] += dur if not any(n == e["name"] for _, n in stack) else 0
            calls[e["name"]] += 1
            stack.append((ts + dur, e["name"]))
    wall_ms = (end - begin) / 1000
    total_self = sum(self_us.values()) / 1000
    print(f"traced wall {wall_ms:.1f} ms over {a.steps} step(s): {wall_ms / a.steps:.1f} ms/step; "
          f"{sum(calls.values()) / a.steps:.0f} op calls/step; ops' self time {total_self / a.steps:.1f} ms/step")
    print(f"{'op':48s} {'self ms/step':>12s} {'share':>6s} {'calls/step':>10s} {'incl ms/step':>12s}")
    for name, us in self_us.most_common(a.top):
        print(f"{name[:48]:48s} {us / 1000 / a.steps:12.2f} {us / 1000 / max(total_self, 1e-9):6.1%} "
              f"{calls[name] / a.steps:10.0f} {incl_us[name] / 1000 / a.steps:12.2f}")


if __name__ == "__main__":
    main()
