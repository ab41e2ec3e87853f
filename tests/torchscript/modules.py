"""TorchScript modules for tests/integration/test_torchscript.cpp, made at test time (nothing binary is committed),
and PyTorch's own (eager, unscripted) output for the inputs a test sent, as the reference for the served chunks.

    modules.py make DIR                          a.pt, b.pt (flow, seeds 1 and 2), act.pt, wrong_signature.pt,
                                                 wrong_output.pt, no_meta.pt, raises.pt
    modules.py reference DIR NAME IN.json OUT.json
"""
import json
import os
import sys

import torch
from torch import nn
from typing import Dict

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "torchscript"))
import policies  # noqa: E402

# tests/integration/loopback.h: tiny_config() and vocab
META = policies.meta_of(["agentview", "wrist"], 16, 8, 7, 4,
                        ["<unk>", "pick", "up", "the", "red", "cube", "place", "plate"], 8)
STATS = {"state_mean": [0.1] * 8, "state_std": [0.5] * 8, "action_mean": [0.05 * i for i in range(7)],
         "action_std": [1.0 + 0.1 * i for i in range(7)]}


def build(name):
    """The eager module behind each file, its weights drawn from a fixed seed."""
    torch.manual_seed({"a": 1, "b": 2, "act": 3, "wrong_output": 4}[name])
    if name == "act":
        return policies.ActPolicy(META, STATS, d=32, layers=1, heads=2)
    if name == "wrong_output":  # ignores the noise, so it runs, and returns 3 steps
        return policies.ActPolicy(dict(META, horizon=3), STATS, d=32, layers=1, heads=2)
    return policies.FlowPolicy(META, STATS, d=32, layers=1, heads=2, steps=3)


class RaisesOnLargeState(nn.Module):
    """The contract's signature; raises when a robot's state[0] exceeds 100 (an error inside the module)."""

    def forward(self, images: Dict[str, torch.Tensor], state: torch.Tensor, tokens: torch.Tensor,
                noise: torch.Tensor) -> torch.Tensor:
        if bool((state[:, 0] > 100.0).any()):
            raise RuntimeError("state[0] above 100")
        return noise + state[:, :1].unsqueeze(2)


class WrongSignature(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x


def make(out):
    os.makedirs(out, exist_ok=True)
    for name in ("a", "b", "act"):
        policies.export(build(name), META, os.path.join(out, name + ".pt"))
    # returns 3 steps where its metadata says 4: refused by the trial batch at load
    policies.export(build("wrong_output"), META, os.path.join(out, "wrong_output.pt"))
    torch.jit.save(torch.jit.script(WrongSignature()), os.path.join(out, "wrong_signature.pt"),
                   _extra_files={"lit_meta.json": json.dumps(META)})
    torch.jit.save(torch.jit.script(build("a").eval()), os.path.join(out, "no_meta.pt"))
    policies.export(RaisesOnLargeState(), META, os.path.join(out, "raises.pt"))


def reference(folder, name, inputs, out):
    model = build(name).eval()
    model.load_state_dict(torch.jit.load(os.path.join(folder, name + ".pt")).state_dict())
    side, H, A = META["image_size"], META["horizon"], META["action_dim"]
    chunks = []
    with torch.no_grad():
        for r in json.load(open(inputs)):  # one at a time: the reference knows nothing of batches
            images = {c: torch.tensor(r["images"][c], dtype=torch.uint8).view(1, side, side, 3) for c in META["cameras"]}
            tokens = torch.tensor([policies.tokenize(r["instruction"], META["vocabulary"], META["max_lang_tokens"])])
            chunk = model(images, torch.tensor([r["state"]]), tokens, torch.tensor(r["noise"]).view(1, H, A))
            chunks.append(chunk.flatten().tolist())
    json.dump(chunks, open(out, "w"))


if __name__ == "__main__":
    torch.set_num_threads(1)
    if sys.argv[1] == "make":
        make(sys.argv[2])
    else:
        reference(*sys.argv[2:6])
