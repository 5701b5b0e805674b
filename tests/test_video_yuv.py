"""The writer's RGB -> yuv420p conversion (viz/yuv.py) against ffmpeg's own, and the MP4s written
both ways (RenderOptions.yuv = "render" | "ffmpeg") decoding to the same picture."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from ucat_twin.core.errors import ConfigError
from ucat_twin.viz.options import RenderOptions
from ucat_twin.viz.yuv import i420_size, rgb_to_i420

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")


def _test_image(h: int = 90, w: int = 160, seed: int = 3) -> np.ndarray:
    """Gradients in all three channels, flat patches with sharp edges, and noise: every code path
    of a converter (each channel's weight, the 2 x 2 chroma mean, clipping at 0 and 255)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([255 * xx / (w - 1), 255 * yy / (h - 1), 255 * (1 - xx / (w - 1)) * (yy / (h - 1))], axis=2)
    img[10:40, 20:60] = (250, 10, 10)
    img[50:80, 90:150] = (5, 240, 30)
    img[60:70, 10:30] = (0, 0, 0)
    img[20:30, 120:150] = (255, 255, 255)
    img[:, 70:80] += rng.normal(0, 40, size=(h, 10, 3))
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _ffmpeg_i420(rgb: np.ndarray, pix_fmt: str) -> np.ndarray:
    h, w = rgb.shape[:2]
    data = rgb if pix_fmt == "rgb24" else rgb[:, :, ::-1]
    p = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-f", "rawvideo", "-s", f"{w}x{h}",
                        "-pix_fmt", pix_fmt, "-i", "-", "-pix_fmt", "yuv420p", "-f", "rawvideo", "-"],
                       input=np.ascontiguousarray(data).tobytes(), capture_output=True, check=True)
    return np.frombuffer(p.stdout, dtype=np.uint8)


def test_conversion_matches_ffmpegs_within_one_level():
    img = _test_image()
    ours = rgb_to_i420(img).astype(int)
    n_y = img.shape[0] * img.shape[1]
    assert ours.shape == (i420_size(*img.shape[:2]),) == (n_y * 3 // 2,)
    # ffmpeg's 2 x 2 path (bgr24 in): every sample within one level
    box = _ffmpeg_i420(img, "bgr24").astype(int)
    assert np.abs(ours - box).max() <= 1
    # ffmpeg's rgb24 path (the earlier writer's): the same luma to a level; its chroma filter is
    # bicubic, so sharp edges differ, the average by a fraction of a level
    bicubic = _ffmpeg_i420(img, "rgb24").astype(int)
    assert np.abs(ours[:n_y] - bicubic[:n_y]).max() <= 1
    assert np.abs(ours[n_y:] - bicubic[n_y:]).mean() < 1.0


def test_known_colours_convert_to_bt601_limited_range():
    img = np.zeros((2, 8, 3), np.uint8)
    img[:, 0:2] = (0, 0, 0)
    img[:, 2:4] = (255, 255, 255)
    img[:, 4:6] = (255, 0, 0)
    img[:, 6:8] = (0, 0, 255)
    out = rgb_to_i420(img)
    y, cb, cr = out[:16].reshape(2, 8)[0, ::2], out[16:20], out[20:24]
    # BT.601 limited range: black (16, 128, 128), white (235, 128, 128), red (81, 90, 240), blue (41, 240, 110)
    assert y.tolist() == [16, 235, 81, 41]
    assert cb.tolist() == [128, 128, 90, 240]
    assert cr.tolist() == [128, 128, 240, 110]


def test_bad_frames_and_buffers_are_refused():
    with pytest.raises(ValueError, match="even height"):
        rgb_to_i420(np.zeros((3, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8 array of 24 bytes"):
        rgb_to_i420(np.zeros((2, 8, 3), np.uint8), np.empty(10, np.uint8))


@pytest.mark.parametrize("kwargs, message", [
    (dict(yuv="gpu"), "yuv = 'gpu' is not allowed; it must be one of render, ffmpeg"),
    (dict(encoder_threads=-1), "encoder_threads = -1 is not allowed; it must be an integer in [0, 64]"),
    (dict(encoder_threads=1.5), "encoder_threads = 1.5 is not allowed"),
])
def test_bad_encoder_options_name_option_value_and_allowed(kwargs, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        RenderOptions(width=64, height=36, **kwargs).resolve(None)


def test_videos_written_with_either_conversion_decode_to_the_same_picture(tmp_path):
    """The same 12 frames through the writer both ways: the decoded pictures agree to a level on
    average (a swapped channel or chroma plane would be off by tens of levels)."""
    import imageio.v2 as imageio

    from ucat_twin.viz.video import FFmpegWriter

    base = _test_image(90, 160)
    clips = [np.roll(base, 4 * k, axis=1) for k in range(12)]
    decoded = {}
    for yuv, threads in (("render", 1), ("ffmpeg", 0)):
        path = tmp_path / f"{yuv}.mp4"
        with FFmpegWriter(path, RenderOptions(width=160, height=90, fps=30, crf=10, yuv=yuv,
                                              encoder_threads=threads).resolve(None)) as w:
            for f in clips:
                w.append_data(f)
        decoded[yuv] = np.stack(list(imageio.mimread(path, memtest=False))).astype(int)
    assert decoded["render"].shape == decoded["ffmpeg"].shape == (12, 90, 160, 3)
    assert np.abs(decoded["render"] - decoded["ffmpeg"]).mean() < 1.5
    assert np.abs(decoded["render"] - np.stack(clips)).mean() < 4.0  # and both look like the input
