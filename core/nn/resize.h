// File: core/nn/resize.h
//
// Bicubic resampling of a channels-last grid with the semantics of PyTorch's
// F.interpolate(mode='bicubic', align_corners=False, scale_factor=s,
// recompute_scale_factor=None), the call DINO's interpolate_pos_encoding
// makes (../shared/docs/research/dino.md §1):
//   output size  out = floor(in * s),
//   source coord src = (dst + 0.5) / s - 0.5   (the GIVEN scale, not in/out),
//   taps floor(src) - 1 .. floor(src) + 2, indices clamped to [0, in - 1],
//   Keys cubic convolution with A = -0.75, separable over y and x.
#ifndef TRANSEG_CORE_NN_RESIZE_H_
#define TRANSEG_CORE_NN_RESIZE_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

// Keys' cubic convolution parameter used by PyTorch (and OpenCV).
inline constexpr float kCubicA = -0.75f;

// Resamples `src` [in_h * in_w, C] (row y*in_w + x holds the C channels of
// pixel (y, x)) to `dst` [out_h * out_w, C] with the source coordinates given
// by `scale_h` and `scale_w` as above. out_h and out_w are the caller's (for
// DINO: floor(in * scale)). Preconditions: in_h, in_w, out_h, out_w >= 1,
// scales > 0, src.rows() == in_h * in_w; `dst` does not alias `src`.
void BicubicResizeScaleFactor(const RowMatrix& src, int in_h, int in_w,
                              int out_h, int out_w, double scale_h,
                              double scale_w, RowMatrix* dst);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_RESIZE_H_
