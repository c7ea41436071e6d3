// File: core/nn/resize.h
//
// Bicubic resampling of a channels-last grid with the semantics of PyTorch's
// F.interpolate(mode='bicubic', align_corners=False), in the two forms that
// DINO's and DINOv2's interpolate_pos_encoding call.
//
// BicubicResizeScaleFactor: scale_factor=s, recompute_scale_factor=None,
// antialias=False (DINO, and DINOv2 without registers; dino.md §1):
//   output size  out = floor(in * s),
//   source coord src = (dst + 0.5) / s - 0.5   (the GIVEN scale, not in/out),
//   taps floor(src) - 1 .. floor(src) + 2, indices clamped to [0, in - 1],
//   Keys cubic convolution with A = -0.75, separable over y and x.
#ifndef TRANSEG_CORE_NN_RESIZE_H_
#define TRANSEG_CORE_NN_RESIZE_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

// Keys' cubic convolution parameter of PyTorch's (and OpenCV's) bicubic.
inline constexpr float kCubicA = -0.75f;
// The parameter of PyTorch's antialiased bicubic (PIL's, Keys' proposal).
inline constexpr float kCubicAntialiasA = -0.5f;

// Resamples `src` [in_h * in_w, C] (row y*in_w + x holds the C channels of
// pixel (y, x)) to `dst` [out_h * out_w, C] with the source coordinates given
// by `scale_h` and `scale_w` as above. out_h and out_w are the caller's (for
// DINO: floor(in * scale)). Preconditions: in_h, in_w, out_h, out_w >= 1,
// scales > 0, src.rows() == in_h * in_w; `dst` does not alias `src`.
void BicubicResizeScaleFactor(const RowMatrix& src, int in_h, int in_w,
                              int out_h, int out_w, double scale_h,
                              double scale_w, RowMatrix* dst);

// BicubicResizeAntialias: size=(out_h, out_w), antialias=True (DINOv2 with
// registers), PyTorch's separable _upsample_bicubic2d_aa (PIL's filter):
//   scale s = in / out, support = 2 * max(s, 1), filter stretch max(s, 1),
//   centre c = s * (dst + 0.5), taps j in [max(int(c - support + 0.5), 0),
//   min(int(c + support + 0.5), in)) (no clamping: taps outside are dropped),
//   weight Keys(A = -0.5)((j - c + 0.5) / max(s, 1)), normalised to sum 1;
//   width first, then height.
// Preconditions as above.
void BicubicResizeAntialias(const RowMatrix& src, int in_h, int in_w, int out_h,
                            int out_w, RowMatrix* dst);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_RESIZE_H_
