#!/usr/bin/env python3
"""An openpi-style robot loop on lit-serve's Python client: one action per 10 Hz tick from the action broker,
which asks the server for the next chunk when half the current one is left.

  PYTHONPATH=build/python python3 examples/python/policy_loop.py [--domain 0] [--ticks 30]

The cameras and state here are stand-ins (noise and a point that follows the actions); a real robot passes its
own frames, (H, W, 3) uint8 RGB, and its 8-D end-effector state.
"""
import argparse
import time

import numpy as np

import lit_serve


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--domain", type=int, default=0)
    p.add_argument("--vendor", default="fastdds")
    p.add_argument("--model", default="")
    p.add_argument("--ticks", type=int, default=30)
    p.add_argument("--instruction", default="put the red cube on the plate")
    args = p.parse_args()

    client = lit_serve.Client(model=args.model, vendor=args.vendor, domain=args.domain,
                              fastdds_profiles="configs/qos/fastdds_loopback.xml",
                              cyclone_config="configs/qos/cyclone_loopback.xml")
    if not client.wait_for_server(20.0):
        raise SystemExit("no lit-server")
    meta = client.metadata()
    size = meta["image_size"]
    print(f"model {meta['name']} ({meta['version']}): cameras {meta['cameras']}, horizon {meta['horizon']}")
    broker = lit_serve.ActionBroker(client, replan_threshold=0.5)
    rng = np.random.default_rng(0)
    state = np.array([-0.15, 0.0, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0], np.float32)
    for tick in range(args.ticks):
        images = {cam: rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for cam in meta["cameras"]}
        action = broker.next(images=images, instruction=args.instruction, state=state, seed=tick, wait_s=1.0)
        if action is None:
            print(f"tick {tick}: no action ({broker.last_error})")
            continue
        state[:3] += 0.01 * action[:3]  # the stand-in robot moves a little
        print(f"tick {tick}: action {np.array2string(action, precision=3)}")
        time.sleep(0.1)


if __name__ == "__main__":
    main()
