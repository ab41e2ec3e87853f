"""Export one of policies.py's policies, untrained, for a first try of lit-server's TorchScript backend (train.py
trains one on the sim's demonstrations instead).

    python3 examples/torchscript/export.py --policy flow --out models/repo/flow.pt
    build/server/lit-server --config configs/server.yaml --repository models/repo
    build/client/lit-client --model flow --image agentview=examples/obs/agentview.png \
        --image wrist=examples/obs/wrist.png --instruction "pick up the red cube" --state 0,0,0,0,0,0,0,0
"""
import argparse

import torch

import policies


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", choices=["act", "flow"], default="flow")
    ap.add_argument("--out", required=True)
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--horizon", type=int, default=8)
    ap.add_argument("--vocabulary", nargs="+", default=["pick", "up", "the", "red", "cube", "place", "it", "on",
                                                        "plate", "put", "in", "bowl"])
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    meta = policies.meta_of(["agentview", "wrist"], a.image_size, 8, 7, a.horizon, ["<unk>"] + a.vocabulary, 16)
    stats = {"state_mean": [0.0] * 8, "state_std": [1.0] * 8, "action_mean": [0.0] * 7, "action_std": [1.0] * 7}
    cls = policies.ActPolicy if a.policy == "act" else policies.FlowPolicy
    policies.export(cls(meta, stats), meta, a.out)
    print(f"exported an untrained {a.policy} policy to {a.out}")


if __name__ == "__main__":
    main()
