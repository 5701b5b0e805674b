"""RGB to YUV 4:2:0 (I420) for the H.264 writer, in the render process.

The writer used to hand ffmpeg RGB frames and let its scaler (libswscale) convert them to the
yuv420p that libx264 encodes. Measured on 120 chase frames at 960 x 540 (Mesa llvmpipe machine,
bench's render set-up): ffmpeg spent 2.0 ms of CPU a frame on that conversion alone (its generic
path for rgb24, which filters the chroma with a bicubic kernel), and the pipe carried 1.5 MB a
frame. :func:`rgb_to_i420` does it in about 1.0 ms (compiled, one core), and the pipe then carries
half the bytes. See :mod:`ucat_twin.viz.video` and ``RenderOptions.yuv``.

The conversion is ffmpeg's own default for these frames: ITU-R BT.601 in limited ("TV") range,
Y = 16 + (0.299 R + 0.587 G + 0.114 B) 219/255, Cb = 128 + (B - Y') 0.5/0.886 x 224/255,
Cr = 128 + (R - Y') 0.5/0.701 x 224/255 (Y' the unscaled luma), in 16-bit fixed point (the
coefficients are those of libswscale's tables, rounded to 1/65536), each chroma sample from the
mean of its 2 x 2 block (the chroma position of MPEG-1/JPEG, as swscale's unscaled bgr24 path
does). Against ffmpeg converting the same frame: luma within one level, chroma within one level
of its 2 x 2 path and a fraction of a level on average of its bicubic rgb24 path (tested).
"""

from __future__ import annotations

import numpy as np

from ucat_twin.core.jit import njit

__all__ = ["rgb_to_i420", "i420_size", "Y_COEF", "CB_COEF", "CR_COEF"]

Y_COEF = (16829, 33039, 6416)
"""(R, G, B) weights of Y in units of 1/65536: 0.299, 0.587, 0.114 times 219/255."""
CB_COEF = (-9714, -19070, 28784)
"""(R, G, B) weights of Cb in units of 1/65536: -0.168736, -0.331264, 0.5 times 224/255."""
CR_COEF = (28784, -24103, -4681)
"""(R, G, B) weights of Cr in units of 1/65536: 0.5, -0.418688, -0.081312 times 224/255."""

_Y_OFFSET = (16 << 16) + (1 << 15)  # + 16 levels, rounded (the sum is of one pixel: / 2^16)
_C_OFFSET = (128 << 18) + (1 << 17)  # + 128 levels, rounded (the sum is of four pixels: / 2^18)


def i420_size(height: int, width: int) -> int:
    """Bytes of one I420 frame of even ``height`` x ``width``: a full Y plane and two quarter ones."""
    return height * width + 2 * (height // 2) * (width // 2)


@njit
def _luma(src, n, out):
    ry, gy, by = Y_COEF
    for k in range(n):
        out[k] = (ry * np.int32(src[3 * k]) + gy * np.int32(src[3 * k + 1]) + by * np.int32(src[3 * k + 2])
                  + _Y_OFFSET) >> 16


@njit
def _chroma(rgb, out, sums):
    rb, gb, bb = CB_COEF
    rr, gr, br = CR_COEF
    h, w = rgb.shape[0], rgb.shape[1]
    cw = w // 2
    y_size = h * w
    c_size = (h // 2) * cw
    for r in range(h // 2):
        a = rgb[2 * r]
        b = rgb[2 * r + 1]
        for c in range(w):
            for ch in range(3):
                sums[ch, c] = np.int32(a[c, ch]) + np.int32(b[c, ch])
        cb0 = y_size + r * cw
        cr0 = cb0 + c_size
        for c in range(cw):
            R = sums[0, 2 * c] + sums[0, 2 * c + 1]
            G = sums[1, 2 * c] + sums[1, 2 * c + 1]
            B = sums[2, 2 * c] + sums[2, 2 * c + 1]
            out[cb0 + c] = (rb * R + gb * G + bb * B + _C_OFFSET) >> 18
            out[cr0 + c] = (rr * R + gr * G + br * B + _C_OFFSET) >> 18


def rgb_to_i420(rgb: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The I420 bytes (Y plane, then Cb, then Cr; uint8, 1-D) of an (H, W, 3) uint8 RGB frame of
    even H and W, written into ``out`` when given (``i420_size(H, W)`` bytes)."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] % 2 or rgb.shape[1] % 2:
        raise ValueError(f"frame shape {rgb.shape} is not (even height, even width, 3)")
    h, w = rgb.shape[0], rgb.shape[1]
    n = i420_size(h, w)
    if out is None:
        out = np.empty(n, dtype=np.uint8)
    elif out.shape != (n,) or out.dtype != np.uint8:
        raise ValueError(f"out must be a uint8 array of {n} bytes")
    _luma(rgb.reshape(-1), h * w, out)
    _chroma(rgb, out, np.empty((3, w), dtype=np.int32))
    return out
