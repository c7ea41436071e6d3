#!/usr/bin/python3
"""Golden fixtures for tests/core/vit's DINOv2 cases: DINOv2 run by PyTorch.

Run with Debian's PyTorch (apt-get install python3-torch), from the repo root:
    /usr/bin/python3 tests/testdata/vit/make_dinov2_fixtures.py [--out DIR]
Deterministic: the same bytes every run.

The model below is a small re-implementation of the official module semantics
(built on make_fixtures.py's DINO model, whose patch embedding, CLS, attention
and MLP DINOv2 keeps) of facebookresearch/dinov2 at
b8931f7bf91576930313be2c6d6af376033b35f0:
dinov2/models/vision_transformer.py (DinoVisionTransformer: patch embedding,
CLS, interpolate_pos_encoding with interpolate_offset / interpolate_antialias,
the position embedding added before the registers are inserted after CLS,
forward_features' x_norm_{clstoken,regtokens,patchtokens}),
dinov2/layers/block.py (x + ls1(attn(norm1(x))), x + ls2(mlp(norm2(x)))),
dinov2/layers/layer_scale.py (x * gamma), dinov2/layers/attention.py (fused qkv,
scale head_dim^-0.5; softmax written out instead of scaled_dot_product_attention,
which this torch lacks) and dinov2/hub/backbones.py (img_size 518, patch 14,
init_values 1.0, block_chunks 0; *_reg: 4 registers, interpolate_antialias=True,
interpolate_offset=0.0; others: False, 0.1). LayerNorm eps 1e-6, exact GELU.

Weights and images are make_fixtures.py's counter hash (deterministic_weights.h
computes the same bits), so the full-width models need no weight files:
    dinov2_s14[_reg]   D=384, 6 heads, depth 12, 37x37 grid (ViT-S/14 at 518)
    dinov2_b14[_reg]   D=768, 12 heads, depth 12, 37x37 grid (ViT-B/14 at 518)
at 224x224 and 130x170 (cropped to 126x168). A small model (D=64, 1 head, 2
blocks, patch 14, a 4x4 grid) is written in the official hub layout (bare
state_dict .pth, as torch.hub.load_state_dict_from_url returns it) and in
Hugging Face Dinov2Model / Dinov2WithRegistersModel names (safetensors), with
and without registers, with its outputs at 224x224 and 70x98.
"""
import argparse
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import make_fixtures as mf  # noqa: E402  (hash, image, Attention, Mlp, ...)

OUT = os.path.dirname(os.path.abspath(__file__))

ARCHS = {
    # name: (dim, depth, patch, grid, registers, seed)
    "dinov2_s14": (384, 12, 14, 37, 0, 21),
    "dinov2_s14_reg": (384, 12, 14, 37, 4, 22),
    "dinov2_b14": (768, 12, 14, 37, 0, 23),
    "dinov2_b14_reg": (768, 12, 14, 37, 4, 24),
    "mini2": (64, 2, 14, 4, 0, 31),
    "mini2_reg": (64, 2, 14, 4, 4, 32),
}
IMAGE_SEED = {(224, 224): 101, (130, 170): 105, (70, 98): 106}


def dinov2_weights(seed, dim, depth, patch, grid, registers):
    """DINOv2 hub names: DINO's tensors plus LayerScale, registers, mask."""
    w = mf.deterministic_weights(seed, dim, depth, patch, grid, 4 * dim)

    def put(name, shape, scale, offset=0.0):
        v = mf.uniform(seed, name, int(np.prod(shape))) * np.float32(scale)
        if offset:
            v = v + np.float32(offset)
        w[name] = v.reshape(shape)

    for b in range(depth):
        put(f"blocks.{b}.ls1.gamma", (dim,), 0.25, 0.5)
        put(f"blocks.{b}.ls2.gamma", (dim,), 0.25, 0.5)
    if registers:
        put("register_tokens", (1, registers, dim), 0.5)
    put("mask_token", (1, dim), 0.5)
    return w


class LayerScale(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(dim))

    def forward(self, x):
        return x * self.gamma


class Block(nn.Module):
    def __init__(self, dim, heads, hidden):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = mf.Attention(dim, heads)
        self.ls1 = LayerScale(dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = mf.Mlp(dim, hidden)
        self.ls2 = LayerScale(dim)

    def forward(self, x, return_attention=False):
        y, attn = self.attn(self.norm1(x))
        if return_attention:
            return attn
        x = x + self.ls1(y)
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoVisionTransformer(mf.VisionTransformer):
    """DINO's ViT (make_fixtures.py) with DINOv2's blocks, registers, mask
    token and interpolate_pos_encoding."""

    def __init__(self, patch, dim, depth, heads, hidden, grid, registers,
                 interpolate_offset, interpolate_antialias):
        super().__init__(patch, dim, depth, heads, hidden, grid)
        self.patch_size = patch
        self.num_register_tokens = registers
        self.interpolate_offset = interpolate_offset
        self.interpolate_antialias = interpolate_antialias
        self.register_tokens = nn.Parameter(torch.zeros(1, registers, dim)) if registers else None
        self.blocks = nn.ModuleList([Block(dim, heads, hidden) for _ in range(depth)])
        self.mask_token = nn.Parameter(torch.zeros(1, dim))

    def interpolate_pos_encoding(self, x, w, h):
        # As the official one: "w" is the height (x.shape[2]), "h" the width.
        npatch = x.shape[1] - 1
        N = self.pos_embed.shape[1] - 1
        if npatch == N and w == h:
            return self.pos_embed
        pos_embed = self.pos_embed.float()
        class_pos_embed = pos_embed[:, 0]
        patch_pos_embed = pos_embed[:, 1:]
        dim = x.shape[-1]
        w0 = w // self.patch_size
        h0 = h // self.patch_size
        M = int(math.sqrt(N))
        assert N == M * M
        kwargs = {}
        if self.interpolate_offset:
            sx = float(w0 + self.interpolate_offset) / M
            sy = float(h0 + self.interpolate_offset) / M
            kwargs["scale_factor"] = (sx, sy)
        else:
            kwargs["size"] = (w0, h0)
        patch_pos_embed = F.interpolate(
            patch_pos_embed.reshape(1, M, M, dim).permute(0, 3, 1, 2),
            mode="bicubic", antialias=self.interpolate_antialias, **kwargs)
        assert (w0, h0) == patch_pos_embed.shape[-2:]
        patch_pos_embed = patch_pos_embed.permute(0, 2, 3, 1).view(1, -1, dim)
        return torch.cat((class_pos_embed.unsqueeze(0), patch_pos_embed), dim=1)

    def prepare_tokens(self, x):
        # DINO's: patch embedding, CLS, + the position embedding (this
        # class's interpolation); then the registers after CLS.
        x = super().prepare_tokens(x)
        if self.register_tokens is not None:
            B = x.shape[0]
            x = torch.cat((x[:, :1], self.register_tokens.expand(B, -1, -1), x[:, 1:]), dim=1)
        return x

    def forward_features(self, x):
        x = self.prepare_tokens(x)
        for blk in self.blocks:
            x = blk(x)
        x_norm = self.norm(x)
        r = self.num_register_tokens
        return {"x_norm_clstoken": x_norm[:, 0], "x_norm_regtokens": x_norm[:, 1:r + 1],
                "x_norm_patchtokens": x_norm[:, r + 1:]}


def build(arch, interpolate_offset=None, interpolate_antialias=None):
    """The hub's settings for `arch` unless given (the HF comparison)."""
    dim, depth, patch, grid, registers, seed = ARCHS[arch]
    weights = dinov2_weights(seed, dim, depth, patch, grid, registers)
    if interpolate_offset is None:
        interpolate_offset = 0.0 if registers else 0.1
        interpolate_antialias = bool(registers)
    model = DinoVisionTransformer(patch, dim, depth, dim // 64, 4 * dim, grid, registers,
                                  interpolate_offset, interpolate_antialias)
    model.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()}, strict=True)
    model.eval()
    return model, weights


# DINOv2 sub-layer (or parameter) -> Hugging Face Dinov2Layer's.
DINOV2_LAYERS = {"norm1": "norm1", "attn.proj": "attention.output.dense", "norm2": "norm2",
                 "mlp.fc1": "mlp.fc1", "mlp.fc2": "mlp.fc2",
                 "ls1.gamma": "layer_scale1.lambda1", "ls2.gamma": "layer_scale2.lambda1"}


def save_npy(name, array):
    np.save(os.path.join(OUT, name), np.ascontiguousarray(array, dtype=np.float32))


def run(model, image, patch):
    with torch.no_grad():
        return model.forward_features(mf.preprocess(image, patch))


def main():
    global OUT
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default=OUT)
    OUT = parser.parse_args().out
    os.makedirs(OUT, exist_ok=True)
    torch.set_num_threads(1)
    images = {size: mf.deterministic_image(seed, *size) for size, seed in IMAGE_SEED.items()}

    for arch in ARCHS:
        model, weights = build(arch)
        patch = ARCHS[arch][2]
        sizes = [(224, 224), (70, 98)] if arch.startswith("mini") else [(224, 224), (130, 170)]
        for (h, w) in sizes:
            out = run(model, images[(h, w)], patch)
            prefix = f"{arch}_{h}x{w}"
            save_npy(prefix + "_patch_tokens.npy", out["x_norm_patchtokens"][0].numpy())
            save_npy(prefix + "_cls_token.npy", out["x_norm_clstoken"][0].numpy())
            if ARCHS[arch][4]:
                save_npy(prefix + "_register_tokens.npy", out["x_norm_regtokens"][0].numpy())
            gap = ""
            if not ARCHS[arch][4]:
                # What Hugging Face's modeling_dinov2.py rule (size=, no
                # offset, no antialias) gives instead; docs/vit.md quotes it.
                # (modeling_dinov2_with_registers.py agrees with the hub.)
                hf_model, _ = build(arch, interpolate_offset=0.0, interpolate_antialias=False)
                hf = run(hf_model, images[(h, w)], patch)
                gap = (hf["x_norm_patchtokens"] - out["x_norm_patchtokens"]).abs().max().item()
                gap = f", HF modeling_dinov2 rule differs by up to {gap:.3e}"
            print(f"{prefix}: patch tokens {tuple(out['x_norm_patchtokens'].shape)}{gap}")
        if arch.startswith("mini"):
            with torch.no_grad():
                attn = model.get_last_selfattention(mf.preprocess(images[(70, 98)], patch))[0]
            save_npy(f"{arch}_70x98_attention.npy", attn.numpy())
            torch.save({k: torch.from_numpy(v) for k, v in weights.items()},
                       os.path.join(OUT, f"{arch}_hub.pth"))
            mf.write_safetensors(os.path.join(OUT, f"{arch}_hf.safetensors"),
                                 mf.hf_names(weights, DINOV2_LAYERS))

    # PyTorch's antialiased bicubic (size=) on a 6x5 grid -> 9x3: up in one
    # direction, down in the other.
    grid = torch.from_numpy(mf.uniform(8, "bicubic_aa", 3 * 30).reshape(1, 3, 6, 5))
    out = F.interpolate(grid, size=(9, 3), mode="bicubic", antialias=True)
    save_npy("bicubic_aa_6x5x3.npy", grid[0].permute(1, 2, 0).numpy())
    save_npy("bicubic_aa_9x3x3.npy", out[0].permute(1, 2, 0).numpy())


if __name__ == "__main__":
    main()
