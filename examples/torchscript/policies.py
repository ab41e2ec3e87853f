"""Two small robot policies in PyTorch that lit-server serves as TorchScript (docs/serving.md, "TorchScript policies").

ActPolicy   ACT-style: a transformer encoder over camera, state and instruction tokens, a decoder of `horizon`
            learnt queries, one chunk of actions (deterministic: ACT's latent is zero at inference).
FlowPolicy  flow-matching: the same encoder, then `steps` Euler steps of a velocity network from the noise the
            server passes in (so the same request seed gives the same chunk).

Both take exactly the contract's arguments:
    forward(images: Dict[str, Tensor]  camera -> (B, S, S, 3) uint8, row 0 at the top
            state: Tensor              (B, state_dim) float32, robot units
            tokens: Tensor             (B, max_lang_tokens) int64, padded with len(vocabulary)
            noise: Tensor)             (B, horizon, action_dim) float32, N(0, 1)
        -> Tensor                      (B, horizon, action_dim) float32, robot units
and keep their normalisation statistics as buffers, so the exported file is all a server needs.
"""
import json
import re
from typing import Dict, List

import torch
from torch import nn

FORMAT = "lit-torchscript/1"


def words(text: str) -> List[str]:
    """The documented tokenizer: lower-case, split at every character that is not a letter or digit."""
    return re.findall(r"[a-z0-9]+", text.lower())


def tokenize(text: str, vocabulary: List[str], max_tokens: int) -> List[int]:
    """Token ids as lit-server computes them: unknown words are 0 (<unk>), padded with len(vocabulary)."""
    index = {w: i for i, w in enumerate(vocabulary)}
    ids = [index.get(w, 0) for w in words(text)][:max_tokens]
    return ids + [len(vocabulary)] * (max_tokens - len(ids))


class Block(nn.Module):
    """Pre-norm transformer block: self-attention, or cross-attention to `memory` when given."""

    def __init__(self, d: int, heads: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(d)
        self.attn = nn.MultiheadAttention(d, heads, batch_first=True)
        self.norm2 = nn.LayerNorm(d)
        self.mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d))

    def forward(self, x: torch.Tensor, memory: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = self.norm1(x)
        kv = memory if memory.size(1) > 0 else h
        x = x + self.attn(h, kv, kv, key_padding_mask=mask, need_weights=False)[0]
        return x + self.mlp(self.norm2(x))


class Encoder(nn.Module):
    """Camera images (a conv stem per camera, one token per cell of its 8x8 map), state and instruction tokens
    through a transformer encoder."""

    def __init__(self, meta: dict, d: int, layers: int, heads: int, state_mean, state_std):
        super().__init__()
        self.cameras: List[str] = list(meta["cameras"])
        self.pad = len(meta["vocabulary"])
        size = meta["image_size"]
        self.stem = nn.Sequential(
            nn.Conv2d(3, 16, 3, 2, 1), nn.GroupNorm(4, 16), nn.GELU(),
            nn.Conv2d(16, 32, 3, 2, 1), nn.GroupNorm(8, 32), nn.GELU(),
            nn.Conv2d(32, d, 3, 2, 1), nn.GroupNorm(8, d), nn.GELU())
        cells = (size // 8) * (size // 8)
        self.camera_pos = nn.Parameter(torch.randn(len(self.cameras), cells, d) * 0.02)
        self.state_in = nn.Linear(meta["state_dim"], d)
        self.word = nn.Embedding(self.pad + 1, d, padding_idx=self.pad)
        self.word_pos = nn.Parameter(torch.randn(meta["max_lang_tokens"], d) * 0.02)
        self.blocks = nn.ModuleList([Block(d, heads) for _ in range(layers)])
        self.norm = nn.LayerNorm(d)
        self.register_buffer("state_mean", torch.as_tensor(state_mean, dtype=torch.float32))
        self.register_buffer("state_std", torch.as_tensor(state_std, dtype=torch.float32))

    def forward(self, images: Dict[str, torch.Tensor], state: torch.Tensor, tokens: torch.Tensor):
        parts: List[torch.Tensor] = []
        for c, name in enumerate(self.cameras):
            x = images[name].permute(0, 3, 1, 2).float() / 127.5 - 1.0
            f = self.stem(x).flatten(2).transpose(1, 2)  # (B, cells, d)
            parts.append(f + self.camera_pos[c])
        s = self.state_in((state - self.state_mean) / self.state_std).unsqueeze(1)
        w = self.word(tokens) + self.word_pos
        x = torch.cat([s, w] + parts, dim=1)
        pad = torch.zeros(x.shape[:2], dtype=torch.bool, device=x.device)
        pad[:, 1:1 + tokens.size(1)] = tokens == self.pad
        empty = x[:, :0]
        for b in self.blocks:
            x = b(x, empty, pad)
        return self.norm(x), pad


class Chunked(nn.Module):
    """What both policies share: the metadata, the encoder and the action statistics."""

    def __init__(self, meta: dict, d: int, layers: int, heads: int, stats: dict):
        super().__init__()
        self.horizon = int(meta["horizon"])
        self.action_dim = int(meta["action_dim"])
        self.encoder = Encoder(meta, d, layers, heads, stats["state_mean"], stats["state_std"])
        self.register_buffer("action_mean", torch.as_tensor(stats["action_mean"], dtype=torch.float32))
        self.register_buffer("action_std", torch.as_tensor(stats["action_std"], dtype=torch.float32))

    def unnormalise(self, a: torch.Tensor) -> torch.Tensor:
        return a * self.action_std + self.action_mean


class ActPolicy(Chunked):
    def __init__(self, meta: dict, stats: dict, d: int = 64, layers: int = 2, heads: int = 4):
        super().__init__(meta, d, layers, heads, stats)
        self.queries = nn.Parameter(torch.randn(self.horizon, d) * 0.02)
        self.decoder = nn.ModuleList([Block(d, heads) for _ in range(layers)])
        self.head = nn.Linear(d, self.action_dim)

    def normalised(self, images: Dict[str, torch.Tensor], state: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        memory, pad = self.encoder(images, state, tokens)
        q = self.queries.unsqueeze(0).expand(state.size(0), -1, -1)
        for b in self.decoder:
            q = b(q, memory, pad)
        return self.head(q)

    def forward(self, images: Dict[str, torch.Tensor], state: torch.Tensor, tokens: torch.Tensor,
                noise: torch.Tensor) -> torch.Tensor:
        return self.unnormalise(self.normalised(images, state, tokens))

    def loss(self, images, state, tokens, actions_normalised):
        return (self.normalised(images, state, tokens) - actions_normalised).abs().mean()


class FlowPolicy(Chunked):
    def __init__(self, meta: dict, stats: dict, d: int = 64, layers: int = 2, heads: int = 4, steps: int = 10):
        super().__init__(meta, d, layers, heads, stats)
        self.steps = steps
        n = self.horizon * self.action_dim
        self.velocity = nn.Sequential(nn.Linear(n + 1 + d, 256), nn.GELU(), nn.Linear(256, 256), nn.GELU(),
                                      nn.Linear(256, n))

    def context(self, images: Dict[str, torch.Tensor], state: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        memory, pad = self.encoder(images, state, tokens)
        keep = (~pad).unsqueeze(-1).float()
        return (memory * keep).sum(1) / keep.sum(1)

    def v(self, x: torch.Tensor, t: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return self.velocity(torch.cat([x, t, c], dim=1))

    def forward(self, images: Dict[str, torch.Tensor], state: torch.Tensor, tokens: torch.Tensor,
                noise: torch.Tensor) -> torch.Tensor:
        c = self.context(images, state, tokens)
        x = noise.flatten(1)
        dt = 1.0 / self.steps
        for k in range(self.steps):
            t = torch.full((x.size(0), 1), k * dt, dtype=x.dtype, device=x.device)
            x = x + dt * self.v(x, t, c)
        return self.unnormalise(x.view(-1, self.horizon, self.action_dim))

    def loss(self, images, state, tokens, actions_normalised):
        c = self.context(images, state, tokens)
        a = actions_normalised.flatten(1)
        x0 = torch.randn_like(a)
        t = torch.rand(a.size(0), 1)
        return ((self.v((1 - t) * x0 + t * a, t, c) - (a - x0)) ** 2).mean()


def meta_of(cameras: List[str], image_size: int, state_dim: int, action_dim: int, horizon: int,
            vocabulary: List[str], max_lang_tokens: int) -> dict:
    """lit_meta.json: what lit-server publishes and checks requests against."""
    return {"format": FORMAT, "cameras": cameras, "image_size": image_size, "state_dim": state_dim,
            "action_dim": action_dim, "horizon": horizon, "instruction": "tokens", "vocabulary": vocabulary,
            "max_lang_tokens": max_lang_tokens}


def export(policy: nn.Module, meta: dict, path: str) -> None:
    """torch.jit.script, then saved with its metadata inside the archive (written beside, then renamed: a
    watched repository never sees half a file)."""
    import os
    scripted = torch.jit.script(policy.eval())
    tmp = path + ".part"
    torch.jit.save(scripted, tmp, _extra_files={"lit_meta.json": json.dumps(meta)})
    os.replace(tmp, path)
