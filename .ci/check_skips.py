#!/usr/bin/env python3
"""Fails when a ctest run skipped a test that .ci/allowed_skips does not name for that run.

    check_skips.py RUN JUNIT_XML [ALLOWED]      (RUN: release | asan; JUNIT_XML: ctest --output-junit)

ctest counts a skipped test (SKIP_RETURN_CODE, GTEST_SKIP) as passed; CI must not go green with an area
skipped unseen. Prints every skip, then exits 1 if any is not allowed (or the file lists no test at all).
"""
import sys
import xml.etree.ElementTree as ET
from pathlib import Path


def cpu_flags():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.partition(":")[2].split())
    except OSError:
        pass
    return set()


def allowed_skips(path, run):
    """RUN TEST [cpu-lacks:FLAG]  # reason. With cpu-lacks the skip is allowed only on a CPU without FLAG, so a
    hardware-gated test (bf16) may skip where the hardware is missing and fails CI where it is present."""
    allowed, flags = {}, cpu_flags()
    for line in Path(path).read_text().splitlines():
        entry, _, reason = line.partition("#")
        fields = entry.split()
        if not fields:
            continue
        condition = fields[2] if len(fields) == 3 else ""
        if len(fields) not in (2, 3) or not reason.strip() or (condition and not condition.startswith("cpu-lacks:")):
            sys.exit(f"{path}: '{line}': expected 'RUN TEST [cpu-lacks:FLAG]  # reason'")
        if fields[0] == run and (not condition or condition.partition(":")[2] not in flags):
            allowed[fields[1]] = reason.strip()
    return allowed


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    run, junit = sys.argv[1], sys.argv[2]
    allowed = allowed_skips(sys.argv[3] if len(sys.argv) == 4 else Path(__file__).with_name("allowed_skips"), run)
    cases = ET.parse(junit).getroot().iter("testcase")
    ran, unlisted = 0, []
    for case in cases:
        status = case.get("status")
        if status in ("run", "fail"):
            ran += 1
            continue
        name = case.get("name")
        skipped = case.find("skipped")
        why = skipped.get("message") if skipped is not None else status
        verdict = f"allowed: {allowed[name]}" if name in allowed else "NOT ALLOWED"
        print(f"check_skips {run}: {name} did not run ({why}); {verdict}")
        if name not in allowed:
            unlisted.append(name)
    if ran == 0:
        sys.exit(f"check_skips {run}: {junit} records no test that ran")
    if unlisted:
        sys.exit(f"check_skips {run}: {len(unlisted)} test(s) skipped outside .ci/allowed_skips: {', '.join(unlisted)}")
    print(f"check_skips {run}: {ran} tests ran, no skip outside .ci/allowed_skips")


if __name__ == "__main__":
    main()
