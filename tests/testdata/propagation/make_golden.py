#!/usr/bin/python3
"""Golden outputs of DINO's label propagation on small seeded features.

The functions below are facebookresearch/dino eval_video_segmentation.py's
(label_propagation, restrict_neighborhood, norm_mask and the main loop of
eval_video_segmentation), with the ViT replaced by given features and
read_seg by a given grid label map. Run with Debian's PyTorch:
    /usr/bin/python3 tests/testdata/propagation/make_golden.py
Writes (float32 .npy): golden_features.npy [T, h*w, D] (unnormalised),
golden_seg.npy [h, w] ids of frame 0 on the grid, golden_soft.npy
[T-1, C, h, w] (seg_t of frames 1..T-1) and golden_labels.npy
[T-1, H, W] uint8 (argmax after upsampling and norm_mask, PIL-nearest to the
original size H x W).
"""
import os
import queue
import copy

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

T, H_GRID, W_GRID, DIM, PATCH = 8, 12, 16, 16, 8
ORI_H, ORI_W = 100, 130
N_LAST_FRAMES, NEIGHBORHOOD, TOPK = 3, 4, 5


def restrict_neighborhood(h, w, size_mask_neighborhood):
    mask = torch.zeros(h, w, h, w)
    for i in range(h):
        for j in range(w):
            for p in range(2 * size_mask_neighborhood + 1):
                for q in range(2 * size_mask_neighborhood + 1):
                    if i - size_mask_neighborhood + p < 0 or i - size_mask_neighborhood + p >= h:
                        continue
                    if j - size_mask_neighborhood + q < 0 or j - size_mask_neighborhood + q >= w:
                        continue
                    mask[i, j, i - size_mask_neighborhood + p, j - size_mask_neighborhood + q] = 1
    mask = mask.reshape(h * w, h * w)
    return mask


def norm_mask(mask):
    c, h, w = mask.size()
    for cnt in range(c):
        mask_cnt = mask[cnt, :, :]
        if mask_cnt.max() > 0:
            mask_cnt = mask_cnt - mask_cnt.min()
            mask_cnt = mask_cnt / mask_cnt.max()
            mask[cnt, :, :] = mask_cnt
    return mask


def label_propagation(feat_tar, list_frame_feats, list_segs, mask_neighborhood=None):
    # feat_tar: [h*w, D]; list_frame_feats: [D, h*w] each; list_segs [1,C,h,w].
    ncontext = len(list_frame_feats)
    feat_sources = torch.stack(list_frame_feats)  # nmb_context x dim x h*w
    h, w = H_GRID, W_GRID
    feat_tar = F.normalize(feat_tar, dim=1, p=2)
    feat_sources = F.normalize(feat_sources, dim=1, p=2)
    feat_tar = feat_tar.unsqueeze(0).repeat(ncontext, 1, 1)
    aff = torch.exp(torch.bmm(feat_tar, feat_sources) / 0.1)
    if NEIGHBORHOOD > 0:
        if mask_neighborhood is None:
            mask_neighborhood = restrict_neighborhood(h, w, NEIGHBORHOOD)
            mask_neighborhood = mask_neighborhood.unsqueeze(0).repeat(ncontext, 1, 1)
        aff *= mask_neighborhood
    aff = aff.transpose(2, 1).reshape(-1, h * w)
    tk_val, _ = torch.topk(aff, dim=0, k=TOPK)
    tk_val_min, _ = torch.min(tk_val, dim=0)
    aff[aff < tk_val_min] = 0
    aff = aff / torch.sum(aff, keepdim=True, axis=0)
    list_segs = [s for s in list_segs]
    segs = torch.cat(list_segs)
    nmb_context, C, h, w = segs.shape
    segs = segs.reshape(nmb_context, C, -1).transpose(2, 1).reshape(-1, C).T
    seg_tar = torch.mm(segs, aff)
    seg_tar = seg_tar.reshape(1, C, h, w)
    return seg_tar, mask_neighborhood


def main():
    torch.manual_seed(0)
    n = H_GRID * W_GRID
    # A drifting sequence: frame t = frame 0 + 0.6 * noise_t.
    base = torch.randn(n, DIM)
    feats = [base] + [base + 0.6 * torch.randn(n, DIM) for _ in range(T - 1)]
    yy, xx = np.meshgrid(np.arange(H_GRID), np.arange(W_GRID), indexing="ij")
    seg = np.where(xx < 5, 0, np.where(yy < 6, 1, 2)).astype(np.int64)
    first_seg = F.one_hot(torch.from_numpy(seg), 3).permute(2, 0, 1)[None].float()

    frame1_feat = feats[0].T
    que = queue.Queue(N_LAST_FRAMES)
    mask_neighborhood = None
    softs, labels = [], []
    for cnt in range(1, T):
        used_frame_feats = [frame1_feat] + [pair[0] for pair in list(que.queue)]
        used_segs = [first_seg] + [pair[1] for pair in list(que.queue)]
        frame_tar_avg, mask_neighborhood = label_propagation(
            feats[cnt], used_frame_feats, used_segs, mask_neighborhood)
        if que.qsize() == N_LAST_FRAMES:
            que.get()
        que.put([feats[cnt].T, copy.deepcopy(frame_tar_avg)])
        softs.append(frame_tar_avg[0].numpy().copy())
        frame_tar_avg = F.interpolate(frame_tar_avg, scale_factor=PATCH, mode='bilinear',
                                      align_corners=False, recompute_scale_factor=False)[0]
        frame_tar_avg = norm_mask(frame_tar_avg)
        _, frame_tar_seg = torch.max(frame_tar_avg, dim=0)
        frame_tar_seg = np.array(frame_tar_seg.squeeze().cpu(), dtype=np.uint8)
        frame_tar_seg = np.array(Image.fromarray(frame_tar_seg).resize((ORI_W, ORI_H), 0))
        labels.append(frame_tar_seg)

    out = os.path.dirname(os.path.abspath(__file__))
    np.save(os.path.join(out, "golden_features.npy"), torch.stack(feats).numpy().astype(np.float32))
    np.save(os.path.join(out, "golden_seg.npy"), seg.astype(np.float32))
    np.save(os.path.join(out, "golden_soft.npy"), np.stack(softs).astype(np.float32))
    np.save(os.path.join(out, "golden_labels.npy"), np.stack(labels).astype(np.uint8))


if __name__ == "__main__":
    main()
