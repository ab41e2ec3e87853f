"""Train one of policies.py's policies on the sim's demonstrations (LIBERO-layout HDF5 from `lit-sim collect`) and
export it for lit-server as TorchScript, with its metadata inside the archive.

    python3 examples/torchscript/train.py --data data/sim64x50_regrasp --policy act --steps 3000 --out act.pt

Inputs as the LIT trainer reads them (docs/training.md): cameras agentview (obs/agentview_rgb) and wrist
(obs/eye_in_hand_rgb), upright; state = ee_pos, ee_ori, gripper_states (8 values); actions (7), a chunk of
`--horizon` from each step (the last action repeated past a demo's end); the instruction of each file's
problem_info. A run exports every --export-every steps, so a run cut short still leaves a policy.
"""
import argparse
import glob
import json
import os
import time

import h5py
import numpy as np
import torch

import policies

CAMERAS = {"agentview": "agentview_rgb", "wrist": "eye_in_hand_rgb"}
STATE_KEYS = ["ee_pos", "ee_ori", "gripper_states"]


def shrink(frames, side):
    """(T, S, S, 3) uint8 -> (T, side, side, 3) by the mean of each block, as the server's INTER_AREA resize does
    for a whole factor."""
    f = frames.shape[1] // side
    if f == 1:
        return frames
    t = frames.reshape(len(frames), side, f, side, f, 3).mean(axis=(2, 4))
    return np.rint(t).astype(np.uint8)


def load(folder, demos_per_task, side):
    images = {c: [] for c in CAMERAS}
    states, actions, instructions, starts = [], [], [], []
    for path in sorted(glob.glob(os.path.join(folder, "*.hdf5"))):
        with h5py.File(path, "r") as f:
            instruction = json.loads(f["data"].attrs["problem_info"])["language_instruction"]
            names = sorted(f["data"].keys(), key=lambda n: int(n.split("_")[1]))[:demos_per_task]
            for n in names:
                g = f["data"][n]
                starts.append(sum(len(a) for a in actions))
                for c, key in CAMERAS.items():
                    images[c].append(shrink(g["obs"][key][()], side))
                states.append(np.concatenate([g["obs"][k][()] for k in STATE_KEYS], axis=1).astype(np.float32))
                actions.append(g["actions"][()].astype(np.float32))
                instructions.append(instruction)
    lengths = [len(a) for a in actions]
    return ({c: np.concatenate(v) for c, v in images.items()}, np.concatenate(states), np.concatenate(actions),
            instructions, np.array(starts), np.array(lengths))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--policy", choices=["act", "flow"], default="act")
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--horizon", type=int, default=8)
    ap.add_argument("--demos-per-task", type=int, default=25)
    ap.add_argument("--d-model", type=int, default=64)
    ap.add_argument("--image-size", type=int, default=64, help="the model's side; the demonstrations' 64 shrunk")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--export-every", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.backends.mkldnn.enabled = False  # oneDNN's convolution backward is broken on some hosts (wrong grads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)

    t0 = time.time()
    images, states, actions, instructions, starts, lengths = load(a.data, a.demos_per_task, a.image_size)
    vocabulary = ["<unk>"] + sorted({w for i in instructions for w in policies.words(i)})
    max_tokens = max(len(policies.words(i)) for i in instructions)
    side = images["agentview"].shape[1]
    meta = policies.meta_of(list(CAMERAS), side, states.shape[1], actions.shape[1], a.horizon, vocabulary, max_tokens)
    stats = {"state_mean": states.mean(0), "state_std": np.maximum(states.std(0), 1e-4),
             "action_mean": actions.mean(0), "action_std": np.maximum(actions.std(0), 1e-4)}
    tokens = torch.tensor([policies.tokenize(i, vocabulary, max_tokens) for i in instructions])
    print(f"{len(starts)} demos, {len(states)} steps, {len(vocabulary)} words, loaded in {time.time() - t0:.0f} s",
          flush=True)

    cls = policies.ActPolicy if a.policy == "act" else policies.FlowPolicy
    model = cls(meta, stats, d=a.d_model)
    print(f"{a.policy}: {sum(p.numel() for p in model.parameters())} parameters", flush=True)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    amean, astd = torch.tensor(stats["action_mean"]), torch.tensor(stats["action_std"])
    demo_of = np.repeat(np.arange(len(starts)), lengths)
    offsets = np.arange(a.horizon)
    t0 = time.time()
    for step in range(1, a.steps + 1):
        idx = rng.integers(0, len(states), a.batch)
        d = demo_of[idx]
        last = starts[d] + lengths[d] - 1
        chunk = np.minimum(idx[:, None] + offsets[None, :], last[:, None])  # past the end: the last action
        batch_images = {c: torch.from_numpy(images[c][idx]) for c in CAMERAS}
        target = (torch.from_numpy(actions[chunk]) - amean) / astd
        model.train()
        loss = model.loss(batch_images, torch.from_numpy(states[idx]), tokens[d], target)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        if step % 100 == 0:
            print(f"step {step} loss {loss.item():.4f} ({(time.time() - t0) / step:.3f} s/step)", flush=True)
        if step % a.export_every == 0 or step == a.steps:
            policies.export(model, meta, a.out)
            model.train()
    print(f"exported {a.out}", flush=True)


if __name__ == "__main__":
    main()
