"""Caption text for rendered frames: :class:`TextPainter` draws strings into RGB frames with
matplotlib's FreeType rasteriser (no extra dependency); :func:`darken` shades the caption's box."""

from __future__ import annotations

import collections
import math

import numpy as np

from ucat_twin.core.jit import njit

__all__ = ["TextPainter", "darken"]


@njit
def _blend(frame, y0, x0, alpha, ay0, ax0, h, w, r, g, b):
    """frame[y0 + i, x0 + j] += alpha[ay0 + i, ax0 + j] x (rgb - frame), in float32 and truncated
    to uint8: the arithmetic of the NumPy expression it replaced, element by element (the same
    bytes), without its temporary arrays (with them the whole caption cost 0.6 ms a frame)."""
    c = (np.float32(r), np.float32(g), np.float32(b))
    for i in range(h):
        for j in range(w):
            a = alpha[ay0 + i, ax0 + j]
            for k in range(3):
                v = np.float32(frame[y0 + i, x0 + j, k])
                v += a * (c[k] - v)
                frame[y0 + i, x0 + j, k] = np.uint8(v)


class TextPainter:
    """Draws text into RGB frames with matplotlib's FreeType rasteriser (no extra dependency).

    Each distinct string is rasterised once (an LRU cache of alpha masks), so a caption costs a
    few alpha blends of small arrays per frame."""

    def __init__(self, size_px: int, cache: int = 256):
        from matplotlib import font_manager
        from matplotlib.ft2font import FT2Font

        self.size_px = int(size_px)
        self._font = FT2Font(font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans")))
        self._cache: collections.OrderedDict[str, tuple[np.ndarray, int]] = collections.OrderedDict()
        self._cache_size = int(cache)
        h = self._mask("Ag|y")[0].shape[0]  # tallest glyphs: sets the line pitch
        self.line_height = int(math.ceil(max(h, self.size_px) * 1.25))

    def _mask(self, text: str) -> tuple[np.ndarray, int]:
        """(alpha (h, w) float32 in [0, 1], descent in px below the baseline)."""
        hit = self._cache.get(text)
        if hit is not None:
            self._cache.move_to_end(text)
            return hit
        f = self._font
        f.set_size(self.size_px, 72)
        f.set_text(text, 0.0)
        f.draw_glyphs_to_bitmap(antialiased=True)
        img = np.asarray(f.get_image(), dtype=np.float32) / 255.0
        descent = int(round(f.get_descent() / 64.0))
        out = (img, descent)
        self._cache[text] = out
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return out

    def width(self, text: str) -> int:
        return int(self._mask(text)[0].shape[1])

    def draw(self, frame: np.ndarray, text: str, x: int, baseline: int, rgb) -> None:
        """Blend ``text`` into ``frame`` (H, W, 3) uint8 with its baseline at row ``baseline``."""
        alpha, descent = self._mask(text)
        h, w = alpha.shape
        top = baseline + descent - h
        y0, x0 = max(top, 0), max(x, 0)
        y1, x1 = min(top + h, frame.shape[0]), min(x + w, frame.shape[1])
        if y1 <= y0 or x1 <= x0:
            return
        if frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3:
            r, g, b = (float(np.float32(v)) for v in rgb)
            _blend(frame, y0, x0, alpha, y0 - top, x0 - x, y1 - y0, x1 - x0, r, g, b)
            return
        a = alpha[y0 - top : y1 - top, x0 - x : x1 - x, None]
        region = frame[y0:y1, x0:x1].astype(np.float32)
        region += a * (np.asarray(rgb, dtype=np.float32) - region)
        frame[y0:y1, x0:x1] = region.astype(np.uint8)


def darken(frame: np.ndarray, x0: int, y0: int, x1: int, y1: int, factor: float = 0.45) -> None:
    y0, x0 = max(y0, 0), max(x0, 0)
    y1, x1 = min(y1, frame.shape[0]), min(x1, frame.shape[1])
    if y1 > y0 and x1 > x0:
        region = frame[y0:y1, x0:x1]
        region[...] = (region.astype(np.uint16) * int(round(factor * 256)) >> 8).astype(np.uint8)
