#!/usr/bin/env python3
"""Exports a tiny monodepth2-shaped depth network to ONNX for core/sde tests.

Shape of monodepth2 (nianticlabs/monodepth2 b676244; ../shared/docs/research/
ads.md section 4) at a fraction of the width: a ResNet encoder (conv1 7x7 s2 +
BN + ReLU, maxpool 3x3 s2, four stages of BasicBlocks at strides 4, 8, 16, 32)
and the standard decoder (ConvBlocks: reflection pad 1, 3x3 conv, ELU; nearest
x2 upsampling; skips f[i-1]; sigmoid disparity head at scale 0). Weights are
random (seed 0); the test only checks that OpenCV DNN computes what PyTorch
computes, so trained weights are not needed.

Outputs, named as tiny_monodepth.json says:
  features  decoder upconv(3,1) output, stride 8 (Hoyer's "u3" layer)
  disp      ("disp", 0): sigmoid disparity at input resolution

Also writes the PyTorch reference for one deterministic input image
(tiny_monodepth_input.png, made here) as .npy files: the network input after
preprocessing, both outputs. Run from any directory:
  /usr/bin/python3 tests/testdata/sde/export_tiny_monodepth.py
"""
import json
import os
import struct
import zlib

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
HEIGHT, WIDTH = 64, 128
MEAN, STD = 0.45, 0.225
ENC_CH = [8, 8, 16, 32, 64]
DEC_CH = [4, 8, 16, 16, 32]


class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False),
                                      nn.BatchNorm2d(cout))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class ConvBlock(nn.Module):
    def __init__(self, cin, cout, act=True):
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(cin, cout, 3)
        self.act = act

    def forward(self, x):
        y = self.conv(self.pad(x))
        return F.elu(y) if self.act else y


class TinyMonodepth(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, ENC_CH[0], 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(ENC_CH[0])
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layers = nn.ModuleList([
            BasicBlock(ENC_CH[0], ENC_CH[1], 1),
            BasicBlock(ENC_CH[1], ENC_CH[2], 2),
            BasicBlock(ENC_CH[2], ENC_CH[3], 2),
            BasicBlock(ENC_CH[3], ENC_CH[4], 2)])
        self.up0 = nn.ModuleList()
        self.up1 = nn.ModuleList()
        for i in range(4, -1, -1):
            cin = ENC_CH[-1] if i == 4 else DEC_CH[i + 1]
            self.up0.append(ConvBlock(cin, DEC_CH[i]))
            cskip = DEC_CH[i] + (ENC_CH[i - 1] if i > 0 else 0)
            self.up1.append(ConvBlock(cskip, DEC_CH[i]))
        self.dispconv = ConvBlock(DEC_CH[0], 1, act=False)

    def forward(self, x):
        x = (x - MEAN) / STD
        f = [F.relu(self.bn1(self.conv1(x)))]
        f.append(self.layers[0](self.maxpool(f[0])))
        for layer in self.layers[1:]:
            f.append(layer(f[-1]))
        y = f[4]
        features = None
        for k, i in enumerate(range(4, -1, -1)):
            y = self.up0[k](y)
            y = F.interpolate(y, scale_factor=2, mode="nearest")
            if i > 0:
                y = torch.cat([y, f[i - 1]], 1)
            y = self.up1[k](y)
            if i == 3:
                features = y
        return features, torch.sigmoid(self.dispconv(y))


def write_png_rgb(path, rgb):
    """Minimal 8-bit RGB PNG writer (no Pillow dependency)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[r].tobytes() for r in range(h))
    def chunk(kind, data):
        c = struct.pack(">I", len(data)) + kind + data
        return c + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def main():
    torch.manual_seed(0)
    model = TinyMonodepth()
    # Non-trivial BatchNorm statistics so the folded BN is actually checked.
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 1.5)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    model.eval()

    # A deterministic test image: smooth gradients plus a bright box.
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    rgb = np.stack([(xx * 2) % 256, (yy * 4) % 256, ((xx + yy) * 3) % 256], -1)
    rgb[20:40, 30:70] = [250, 240, 10]
    rgb = rgb.astype(np.uint8)
    write_png_rgb(os.path.join(HERE, "tiny_monodepth_input.png"), rgb)

    x = torch.from_numpy(rgb.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    with torch.no_grad():
        features, disp = model(x)
    np.save(os.path.join(HERE, "tiny_monodepth_features.npy"),
            features[0].numpy().astype(np.float32))
    np.save(os.path.join(HERE, "tiny_monodepth_disp.npy"),
            disp[0, 0].numpy().astype(np.float32))

    # The (x - mean)/std step is inside forward(), so the ONNX graph takes
    # RGB in [0, 1]; the config tells the C++ side to feed exactly that.
    torch.onnx.export(model, x, os.path.join(HERE, "tiny_monodepth.onnx"),
                      input_names=["image"], output_names=["features", "disp"],
                      opset_version=11, do_constant_folding=True)
    config = {
        "onnx": "tiny_monodepth.onnx",
        "input_width": WIDTH,
        "input_height": HEIGHT,
        "input_is_rgb": True,
        "scale": 1.0 / 255.0,
        "mean": [0.0, 0.0, 0.0],
        "std": [1.0, 1.0, 1.0],
        "feature_output": "features",
        "disparity_output": "disp",
    }
    with open(os.path.join(HERE, "tiny_monodepth.json"), "w") as f:
        json.dump(config, f, indent=2)
        f.write("\n")
    print("features", tuple(features.shape), "disp", tuple(disp.shape))


if __name__ == "__main__":
    main()
