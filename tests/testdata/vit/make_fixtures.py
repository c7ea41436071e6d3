#!/usr/bin/python3
"""Golden fixtures for tests/core/vit: DINO's ViT run by PyTorch.

Run with Debian's PyTorch (apt-get install python3-torch), from the repo root:
    /usr/bin/python3 tests/testdata/vit/make_fixtures.py [--out DIR]
It rewrites tests/testdata/vit/ (or DIR) deterministically: the same bytes
every run (checked with --out /tmp/x and cmp).

The model below is written from ../shared/docs/research/dino.md §1 (DINO's
vision_transformer.py): conv patch embedding, CLS first, interpolate_pos_encoding
with scale_factor (H/p + 0.1)/sqrt(N), pre-norm blocks with LayerNorm eps 1e-6,
fused qkv [q|k|v], exact-erf GELU, final norm, get_intermediate_layers and
get_last_selfattention.

Weights and images are not random draws from torch but a counter hash
(lowbias32) mapped to float32 with power-of-two scales. tests/core/vit/
deterministic_weights.h computes the same numbers bit for bit, so the full
12-block models need no weight files in the repository: only their outputs are
stored here. One small model ("mini": D=64, 1 head, 2 blocks, patch 8, a 8x8
position grid) is written in every weight format so the C++ readers are tested
end to end on files written by torch:
    mini_dino.safetensors       DINO names
    mini_hf.safetensors         Hugging Face ViTModel names (q/k/v split)
    mini_state_dict.pth         torch.save(state_dict), as dino_deitsmall8_pretrain.pth
    mini_full_checkpoint.pth    {"teacher": backbone./head., "student": module.backbone./
                                 module.head. (other weights, seed 2), "epoch", "args",
                                 "dino_loss": {"center"}} as main_dino.py writes
"""
import argparse
import json
import math
import os
import struct

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

OUT = os.path.dirname(os.path.abspath(__file__))  # --out replaces it
MASK = 0xFFFFFFFF


# ---------------------------------------------------------------- hashing ---
def lowbias32(x):
    """Chris Wellons' lowbias32 on a uint64 array holding 32-bit values."""
    x = x & MASK
    x ^= x >> 16
    x = (x * 0x7FEB352D) & MASK
    x ^= x >> 15
    x = (x * 0x846CA68B) & MASK
    x ^= x >> 16
    return x


def fnv1a(s):
    h = 0x811C9DC5
    for b in s.encode():
        h = ((h ^ b) * 0x01000193) & MASK
    return h


def uniform(seed, name, count):
    """count float32 values in [-1, 1): element i of tensor `name`."""
    i = np.arange(count, dtype=np.uint64)
    key = np.uint64((fnv1a(name) ^ ((seed * 0x9E3779B9) & MASK)) & MASK)
    x = lowbias32((i * np.uint64(0x85EBCA6B) + key) & np.uint64(MASK))
    u = (x >> np.uint64(8)).astype(np.float32) * np.float32(2.0 ** -24)
    return np.float32(2.0) * u - np.float32(1.0)


def pow2_scale(fan_in):
    return np.float32(2.0 ** -round(math.log2(math.sqrt(fan_in))))


def deterministic_weights(seed, dim, depth, patch, grid, hidden):
    """DINO-named float32 arrays; see deterministic_weights.h for the rules."""
    w = {}

    def put(name, shape, scale, offset=0.0):
        v = uniform(seed, name, int(np.prod(shape))) * np.float32(scale)
        if offset:
            v = v + np.float32(offset)
        w[name] = v.reshape(shape)

    put("cls_token", (1, 1, dim), 0.5)
    put("pos_embed", (1, 1 + grid * grid, dim), 0.5)
    put("patch_embed.proj.weight", (dim, 3, patch, patch), pow2_scale(3 * patch * patch))
    put("patch_embed.proj.bias", (dim,), 2.0 ** -4)
    for b in range(depth):
        p = f"blocks.{b}."
        for norm in ("norm1", "norm2"):
            put(p + norm + ".weight", (dim,), 0.25, 1.0)
            put(p + norm + ".bias", (dim,), 0.125)
        # qkv twice the fan-in scale: sharper attention than a flat softmax.
        put(p + "attn.qkv.weight", (3 * dim, dim), 2 * pow2_scale(dim))
        put(p + "attn.qkv.bias", (3 * dim,), 2.0 ** -4)
        put(p + "attn.proj.weight", (dim, dim), pow2_scale(dim))
        put(p + "attn.proj.bias", (dim,), 2.0 ** -4)
        put(p + "mlp.fc1.weight", (hidden, dim), pow2_scale(dim))
        put(p + "mlp.fc1.bias", (hidden,), 2.0 ** -4)
        put(p + "mlp.fc2.weight", (dim, hidden), pow2_scale(hidden))
        put(p + "mlp.fc2.bias", (dim,), 2.0 ** -4)
    put("norm.weight", (dim,), 0.25, 1.0)
    put("norm.bias", (dim,), 0.125)
    return w


def deterministic_image(seed, h, w):
    """uint8 RGB [h, w, 3]: pixel (y, x, c) is the top byte of a hash."""
    count = h * w * 3
    v = uniform(seed, "image", count)  # reuse the hash; map [-1,1) -> [0,256)
    u8 = np.floor((v.astype(np.float64) + 1.0) * 128.0).astype(np.uint8)
    return u8.reshape(h, w, 3)


# ------------------------------------------------------------- the model ---
class Attention(nn.Module):
    def __init__(self, dim, heads):
        super().__init__()
        self.heads = heads
        self.scale = (dim // heads) ** -0.5
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x):
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        attn = ((q @ k.transpose(-2, -1)) * self.scale).softmax(dim=-1)
        x = (attn @ v).transpose(1, 2).reshape(B, N, C)
        return self.proj(x), attn


class Mlp(nn.Module):
    def __init__(self, dim, hidden):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    def __init__(self, dim, heads, hidden):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, heads)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, hidden)

    def forward(self, x, return_attention=False):
        y, attn = self.attn(self.norm1(x))
        if return_attention:
            return attn
        x = x + y
        return x + self.mlp(self.norm2(x))


class PatchEmbed(nn.Module):
    def __init__(self, patch, dim):
        super().__init__()
        self.patch_size = patch
        self.proj = nn.Conv2d(3, dim, kernel_size=patch, stride=patch)

    def forward(self, x):
        return self.proj(x).flatten(2).transpose(1, 2)


class VisionTransformer(nn.Module):
    def __init__(self, patch, dim, depth, heads, hidden, grid):
        super().__init__()
        self.patch_embed = PatchEmbed(patch, dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + grid * grid, dim))
        self.blocks = nn.ModuleList([Block(dim, heads, hidden) for _ in range(depth)])
        self.norm = nn.LayerNorm(dim, eps=1e-6)

    def interpolate_pos_encoding(self, x, w, h):
        npatch = x.shape[1] - 1
        N = self.pos_embed.shape[1] - 1
        if npatch == N and w == h:
            return self.pos_embed
        class_pos_embed = self.pos_embed[:, 0]
        patch_pos_embed = self.pos_embed[:, 1:]
        dim = x.shape[-1]
        w0 = w // self.patch_embed.patch_size
        h0 = h // self.patch_embed.patch_size
        w0, h0 = w0 + 0.1, h0 + 0.1
        patch_pos_embed = F.interpolate(
            patch_pos_embed.reshape(1, int(math.sqrt(N)), int(math.sqrt(N)), dim).permute(0, 3, 1, 2),
            scale_factor=(w0 / math.sqrt(N), h0 / math.sqrt(N)),
            mode='bicubic',
        )
        assert int(w0) == patch_pos_embed.shape[-2] and int(h0) == patch_pos_embed.shape[-1]
        patch_pos_embed = patch_pos_embed.permute(0, 2, 3, 1).view(1, -1, dim)
        return torch.cat((class_pos_embed.unsqueeze(0), patch_pos_embed), dim=1)

    def prepare_tokens(self, x):
        B, nc, w, h = x.shape
        x = self.patch_embed(x)
        x = torch.cat((self.cls_token.expand(B, -1, -1), x), dim=1)
        return x + self.interpolate_pos_encoding(x, w, h)

    def get_last_selfattention(self, x):
        x = self.prepare_tokens(x)
        for i, blk in enumerate(self.blocks):
            if i < len(self.blocks) - 1:
                x = blk(x)
            else:
                return blk(x, return_attention=True)

    def get_intermediate_layers(self, x, n=1):
        x = self.prepare_tokens(x)
        output = []
        for i, blk in enumerate(self.blocks):
            x = blk(x)
            if len(self.blocks) - i <= n:
                output.append(self.norm(x))
        return output


ARCHS = {
    # name: (dim, depth, patch, grid, seed)
    "vit_tiny8": (192, 12, 8, 28, 11),
    "vit_small8": (384, 12, 8, 28, 12),
    "vit_small16": (384, 12, 16, 14, 13),
    "mini": (64, 2, 8, 8, 1),
}
# (H, W) of the inputs; 230x235 is cropped to the patch multiple.
SIZES = [(224, 224), (160, 224), (230, 235)]
IMAGE_SEED = {(224, 224): 101, (160, 224): 102, (230, 235): 103, (64, 80): 104}


def build(arch, seed=None):
    dim, depth, patch, grid, default_seed = ARCHS[arch]
    seed = default_seed if seed is None else seed
    weights = deterministic_weights(seed, dim, depth, patch, grid, 4 * dim)
    model = VisionTransformer(patch, dim, depth, dim // 64, 4 * dim, grid)
    model.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()}, strict=True)
    model.eval()
    return model, weights


def preprocess(rgb_u8, patch):
    """ToTensor + Normalize(ImageNet) + DINO's crop to a patch multiple."""
    x = torch.from_numpy(rgb_u8).permute(2, 0, 1).float().div(255)
    mean = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
    x = (x - mean) / std
    h, w = x.shape[1] - x.shape[1] % patch, x.shape[2] - x.shape[2] % patch
    return x[:, :h, :w].unsqueeze(0)


def save_npy(name, array):
    np.save(os.path.join(OUT, name), np.ascontiguousarray(array, dtype=np.float32))


def write_safetensors(path, tensors):
    header, blobs, offset = {}, [], 0
    for name in sorted(tensors):
        data = np.ascontiguousarray(tensors[name], dtype='<f4').tobytes()
        header[name] = {"dtype": "F32", "shape": list(tensors[name].shape),
                        "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for b in blobs:
            f.write(b)


# DINO sub-layer -> Hugging Face ViTLayer sub-layer.
VIT_LAYERS = {"norm1": "layernorm_before", "attn.proj": "attention.output.dense",
              "norm2": "layernorm_after", "mlp.fc1": "intermediate.dense",
              "mlp.fc2": "output.dense"}


def hf_names(weights, layer_map=VIT_LAYERS):
    """DINO names -> Hugging Face names (ViTModel's by default), qkv split
    (dino.md §2). A layer_map key may also be a whole parameter name
    ("ls1.gamma" for make_dinov2_fixtures.py)."""
    out = {}
    dim = weights["cls_token"].shape[2]
    for name, v in weights.items():
        if name in ("cls_token", "mask_token", "register_tokens"):
            out["embeddings." + name] = v
        elif name == "pos_embed":
            out["embeddings.position_embeddings"] = v
        elif name.startswith("patch_embed.proj."):
            out["embeddings.patch_embeddings.projection." + name.split(".")[-1]] = v
        elif name.startswith("norm."):
            out["layernorm." + name.split(".")[-1]] = v
        else:
            _, idx, rest = name.split(".", 2)
            prefix = f"encoder.layer.{idx}."
            if rest in layer_map:
                out[prefix + layer_map[rest]] = v
                continue
            layer, kind = rest.rsplit(".", 1)
            if layer == "attn.qkv":
                for i, part in enumerate(("query", "key", "value")):
                    out[prefix + f"attention.attention.{part}.{kind}"] = v[i * dim:(i + 1) * dim]
            else:
                out[prefix + layer_map[layer] + "." + kind] = v
    return out


def main():
    global OUT
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default=OUT)
    OUT = parser.parse_args().out
    os.makedirs(OUT, exist_ok=True)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    images = {size: deterministic_image(IMAGE_SEED[size], *size) for size in IMAGE_SEED}

    # Full-depth official architectures: patch tokens and CLS per input size.
    for arch in ("vit_tiny8", "vit_small8", "vit_small16"):
        model, _ = build(arch)
        patch = ARCHS[arch][2]
        for (h, w) in SIZES:
            with torch.no_grad():
                x = preprocess(images[(h, w)], patch)
                out = model.get_intermediate_layers(x, n=1)[0][0]
                # Numerical noise floor: the same network in float64.
                out64 = model.double().get_intermediate_layers(x.double(), n=1)[0][0]
                model.float()
            print(f"{arch} {h}x{w}: tokens {tuple(out.shape)}, |f32-f64| max "
                  f"{(out.double() - out64).abs().max().item():.2e}")
            save_npy(f"{arch}_{h}x{w}_patch_tokens.npy", out[1:].numpy())
            save_npy(f"{arch}_{h}x{w}_cls_token.npy", out[0].numpy())
        if arch == "vit_small16":
            with torch.no_grad():
                x = preprocess(images[(160, 224)], patch)
                attn = model.get_last_selfattention(x)[0]
                inter = torch.stack(model.get_intermediate_layers(x, n=3))[:, 0]
            save_npy(f"{arch}_160x224_attention.npy", attn.numpy())
            save_npy(f"{arch}_160x224_last3.npy", inter.numpy())

    # The mini model in every weight format, and its outputs.
    model, teacher = build("mini")
    _, student = build("mini", seed=2)
    with torch.no_grad():
        x = preprocess(images[(64, 80)], 8)
        save_npy("mini_64x80_patch_tokens.npy", model.get_intermediate_layers(x)[0][0, 1:].numpy())
        save_npy("mini_64x80_cls_token.npy", model.get_intermediate_layers(x)[0][0, 0].numpy())
        save_npy("mini_64x80_attention.npy", model.get_last_selfattention(x)[0].numpy())
        save_npy("mini_64x80_last2.npy", torch.stack(model.get_intermediate_layers(x, n=2))[:, 0].numpy())
    write_safetensors(os.path.join(OUT, "mini_dino.safetensors"), teacher)
    write_safetensors(os.path.join(OUT, "mini_hf.safetensors"), hf_names(teacher))
    t = {k: torch.from_numpy(v) for k, v in teacher.items()}
    s = {k: torch.from_numpy(v) for k, v in student.items()}
    torch.save(t, os.path.join(OUT, "mini_state_dict.pth"))
    head = {"head.mlp.0.weight": torch.full((4, 64), 0.5), "head.last_layer.weight_g": torch.ones(8, 1)}
    torch.save({
        "teacher": {**{"backbone." + k: v for k, v in t.items()}, **head},
        "student": {**{"module.backbone." + k: v for k, v in s.items()},
                    **{"module." + k: v for k, v in head.items()}},
        "optimizer": {"state": {}, "param_groups": [{"lr": 0.0005}]},
        "epoch": 100,
        "args": argparse.Namespace(arch="vit_mini", patch_size=8),
        "dino_loss": {"center": torch.zeros(1, 8)},
    }, os.path.join(OUT, "mini_full_checkpoint.pth"))

    # Bicubic with DINO's scale-factor semantics on a 5x5 grid -> 7x4.
    grid = torch.from_numpy(uniform(7, "bicubic", 3 * 25).reshape(1, 3, 5, 5))
    up = F.interpolate(grid, scale_factor=(7.1 / 5, 4.1 / 5), mode='bicubic')
    save_npy("bicubic_5x5x3.npy", grid[0].permute(1, 2, 0).numpy())       # [5, 5, 3]
    save_npy("bicubic_7x4x3.npy", up[0].permute(1, 2, 0).numpy())         # [7, 4, 3]


if __name__ == "__main__":
    main()
