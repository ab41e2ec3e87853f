#!/usr/bin/env python3
"""Capacity of one lit-server: the highest open-loop request rate it sustains from N robots with p99 under a bound.

Like perf_analyzer's latency-bound search: lit-load sends Poisson arrivals at a rate R from --robots clients (each
its own writer and readers; --participant-per-robot gives each its own DDS participant, as robots on their own
hosts have), for --duration-s after --warmup-s. A rate is *sustained* when every request got an OK reply, the
throughput is at least 95% of R, and p99 is under --p99-ms. The search doubles R from --start-rate until a rate
fails (or halve until one holds, when the start rate already fails), then bisects between the last sustained and
the first failed rate until they are within --resolution.
One probe's p99 moves by 20-30 ms between repeats on a shared 2-core host, so --repeats N probes each rate N times
and decides on the medians (p99, throughput; every request OK in every probe); each rate's row shows the median
p99 and the spread (min-max) it came from.
--server-cpus and --load-cpus pin the server and the load generator to disjoint cores (sched_setaffinity), so
that the robots' own work on the same host cannot take the server's core.
Every probe records p50/p99, the mean batch size, the server's CPU (cores busy over the probe, from
/proc/PID/stat) and its resident memory (VmRSS after the probe, VmHWM the peak so far), and where the slowest 1%
of requests spent their time (lit-load's p99_tail): in the server's queue, in the engine (their batch's
preprocessing and forward pass), or elsewhere (transport both ways and the hand-offs in client and server).

  bench/capacity.py --checkpoint models/default.safetensors [--robots 64] [--p99-ms 50] [--json out.json]

The server runs as configs/server.yaml says (engine threads `auto`) unless --server-arg adds flags, e.g.
--server-arg=--threads=1. Prints one Markdown row per rate and the verdict.
"""
import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime + stime


def memory_mib(pid):
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) / 1024
    return out


def cpu_list(text):
    """'0,2-3' -> {0, 2, 3}"""
    cpus = set()
    for part in text.split(","):
        first, _, last = part.partition("-")
        cpus.update(range(int(first), int(last or first) + 1))
    return cpus


def pinned(cpus):
    """preexec_fn that pins the child to cpus (None: inherit)"""
    return None if cpus is None else (lambda: os.sched_setaffinity(0, cpus))


# lit-load's p99_tail: the slowest 1%'s mean time in the server's queue, in the engine, elsewhere, and their batch
TAIL_PARTS = ("queue_ms", "engine_ms", "other_ms", "batch_size")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--bin", default="build", help="build directory")
    ap.add_argument("--robots", type=int, default=64)
    ap.add_argument("--participant-per-robot", action="store_true")
    ap.add_argument("--p99-ms", type=float, default=50.0)
    ap.add_argument("--start-rate", type=float, default=32.0)
    ap.add_argument("--max-rate", type=float, default=4096.0)
    ap.add_argument("--min-rate", type=float, default=1.0, help="lowest rate the search halves down to")
    ap.add_argument("--resolution", type=float, default=0.05, help="bisection stops at this relative gap")
    ap.add_argument("--repeats", type=int, default=1, help="probes per rate; the rate is decided on their medians")
    ap.add_argument("--server-cpus", type=cpu_list, default=None, help="pin lit-server to these cores, e.g. 1")
    ap.add_argument("--load-cpus", type=cpu_list, default=None, help="pin lit-load to these cores, e.g. 0")
    ap.add_argument("--duration-s", type=float, default=10.0)
    ap.add_argument("--warmup-s", type=float, default=2.0)
    ap.add_argument("--vendor", default="fastdds")
    ap.add_argument("--domain", type=int, default=None, help="default: a free-looking one in 220-229 (Fast DDS ports allow up to 232)")
    ap.add_argument("--raw", action="store_true", help="send raw RGB8 cameras instead of the PNG files")
    ap.add_argument("--server-arg", action="append", default=[], help="extra lit-server flag, repeatable")
    ap.add_argument("--label", default=None)
    ap.add_argument("--json", default=None, help="write every probe and the verdict here")
    a = ap.parse_args()
    if a.repeats < 1:
        ap.error("--repeats must be at least 1")
    domain = a.domain if a.domain is not None else 220 + random.randrange(10)
    label = a.label or os.path.basename(a.checkpoint)

    work = tempfile.mkdtemp(prefix="lit_capacity.")
    server = subprocess.Popen(
        [f"{a.bin}/server/lit-server", "--config", "configs/server.yaml", "--http-port", "0", "--vendor", a.vendor,
         "--domain", str(domain), "--model", f"policy={a.checkpoint}", "--log-level", "warn"] + a.server_arg,
        stdout=open(f"{work}/server.log", "w"), stderr=subprocess.STDOUT, preexec_fn=pinned(a.server_cpus))
    probes = []

    def probe_once(rate):
        out = f"{work}/probe_{len(probes)}.json"
        cmd = [f"{a.bin}/client/lit-load", "--vendor", a.vendor, "--domain", str(domain), "--robots", str(a.robots),
               "--rate", f"{rate:g}", "--duration-s", str(a.duration_s), "--warmup-s", str(a.warmup_s),
               "--timeout-ms", "10000", "--wait-ms", "30000", "--max-requests", "1000000", "--json", out]
        if a.participant_per_robot:
            cmd.append("--participant-per-robot")
        if a.raw:
            cmd.append("--raw")
        cpu0, t0 = cpu_seconds(server.pid), time.monotonic()
        done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              preexec_fn=pinned(a.load_cpus))
        cpu = (cpu_seconds(server.pid) - cpu0) / (time.monotonic() - t0)
        if done.returncode != 0:
            server_log = open(f"{work}/server.log").read()[-2000:]
            sys.exit(f"capacity: lit-load failed ({done.returncode}):\n{done.stdout}\nlit-server's log:\n{server_log}")
        r = json.load(open(out))[0]
        return {"requests": r["requests"], "not_ok": r["requests"] - r["status"]["OK"],
                "throughput_rps": r["throughput_rps"], "p50_ms": r["p50_ms"], "p99_ms": r["p99_ms"],
                "mean_batch_size": r["mean_batch_size"], "server_cpu_cores": cpu, **memory_mib(server.pid),
                **{f"tail_{part}": r["p99_tail"][part] for part in TAIL_PARTS}}

    def probe(rate):
        runs = [probe_once(rate) for _ in range(a.repeats)]
        med = {k: statistics.median(run[k] for run in runs)
               for k in ("throughput_rps", "p50_ms", "p99_ms", "mean_batch_size", "server_cpu_cores",
                         *(f"tail_{part}" for part in TAIL_PARTS))}
        not_ok = sum(run["not_ok"] for run in runs)
        ok = not_ok == 0 and med["throughput_rps"] >= 0.95 * rate and med["p99_ms"] < a.p99_ms
        p99s = [run["p99_ms"] for run in runs]
        row = {"rate": rate, "sustained": ok, "repeats": runs, "not_ok": not_ok, **med,
               "p99_min_ms": min(p99s), "p99_max_ms": max(p99s),
               "VmRSS": runs[-1]["VmRSS"], "VmHWM": runs[-1]["VmHWM"]}
        probes.append(row)
        spread = f" ({min(p99s):.1f}-{max(p99s):.1f})" if a.repeats > 1 else ""
        print(f"| {label} | {rate:g} | {'yes' if ok else 'no'} | {med['throughput_rps']:.1f} | {med['p50_ms']:.2f} | "
              f"{med['p99_ms']:.2f}{spread} | {med['tail_queue_ms']:.1f} / {med['tail_engine_ms']:.1f} / "
              f"{med['tail_other_ms']:.1f} ({med['tail_batch_size']:.1f}) | {med['mean_batch_size']:.2f} | {med['server_cpu_cores']:.2f} | "
              f"{row['VmRSS']:.1f} | {row['VmHWM']:.1f} | {not_ok} |", flush=True)
        return ok

    try:
        pins = "" if a.server_cpus is None and a.load_cpus is None else \
            f", server on cores {sorted(a.server_cpus or [])} and load on {sorted(a.load_cpus or [])}"
        print(f"# {label}: {a.robots} robots ({'a participant each' if a.participant_per_robot else 'one participant'}),"
              f" {a.vendor}, p99 bound {a.p99_ms:g} ms, {a.repeats} x {a.duration_s:g} s per rate after"
              f" {a.warmup_s:g} s{pins}; medians over the repeats")
        print("| checkpoint | offered req/s | sustained | achieved req/s | p50 ms | p99 ms (min-max) | slowest 1%: queue / "
              "engine / other ms (batch) | mean batch | server CPU (cores) | RSS MiB | peak RSS MiB | not OK |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        good, bad, rate = 0.0, None, a.start_rate
        while rate <= a.max_rate:
            if not probe(rate):
                bad = rate
                break
            good, rate = rate, rate * 2
        # a start rate that already fails: halve down to one that holds, so the bisection has a floor
        while good == 0 and bad is not None and bad / 2 >= a.min_rate:
            if probe(bad / 2):
                good = bad / 2
            else:
                bad = bad / 2
        if bad is not None and good > 0:
            while (bad - good) / good > a.resolution:
                mid = round((good + bad) / 2)
                if mid in (good, bad):
                    break
                if probe(mid):
                    good = mid
                else:
                    bad = mid
        verdict = {"checkpoint": a.checkpoint, "robots": a.robots, "participant_per_robot": a.participant_per_robot,
                   "vendor": a.vendor, "p99_bound_ms": a.p99_ms, "repeats": a.repeats,
                   "server_cpus": sorted(a.server_cpus) if a.server_cpus else None,
                   "load_cpus": sorted(a.load_cpus) if a.load_cpus else None, "capacity_rps": good, "first_failed_rps": bad,
                   "probes": probes, "load_average": os.getloadavg()}
        print(f"capacity: {good:g} req/s sustained with p99 < {a.p99_ms:g} ms"
              + (f" (first failed: {bad:g})" if bad is not None else f" (every rate up to {a.max_rate:g})"))
        if a.json:
            with open(a.json, "w") as f:
                json.dump(verdict, f, indent=2)
    finally:
        server.terminate()
        server.wait(timeout=30)


if __name__ == "__main__":
    main()
