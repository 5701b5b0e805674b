"""Video encoding: an H.264 writer (ffmpeg's libx264 through a pipe), the ``on_tick`` recorder
that grabs frame k at the first control tick whose simulated time is >= k / fps, and
:func:`render_scenario`, one run to one MP4 (written atomically).

The writer runs the ffmpeg binary that imageio-ffmpeg ships (``imageio_ffmpeg.get_ffmpeg_exe``)
itself, rather than through imageio's writer, so that its life is bound to the process that owns
it: on Linux ffmpeg gets ``PR_SET_PDEATHSIG`` = SIGKILL (:mod:`ucat_twin.viz.lifetime`), so it
dies with the render process instead of finishing the file under a name nobody renames or deletes;
it runs in its own process group (a Ctrl-C at the terminal reaches the render process, which stops
ffmpeg itself); and on any exception :meth:`FFmpegWriter.abort` kills it and *waits* for it before
the temporary file is deleted, so no ffmpeg can write the file after its owner cleaned up.
The command line is the one imageio-ffmpeg used (rawvideo in, libx264 yuv420p out), with two
changes measured on 120 chase frames at 960 x 540 (Mesa llvmpipe machine, 2 cores): the frames
reach ffmpeg already in yuv420p (``RenderOptions.yuv = "render"``, converted by
:func:`ucat_twin.viz.yuv.rgb_to_i420`: 1.0 ms of the render process's CPU a frame where ffmpeg's
scaler took 2.0, and half the bytes through the pipe), and x264 runs one thread
(``RenderOptions.encoder_threads``; a render worker has one core, and x264's frame threads cost
CPU to coordinate). The options ``yuv = "ffmpeg"`` and ``encoder_threads = 0`` give the earlier
command line back (rgb24 in, x264's own thread count).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ucat_twin.core.errors import ConfigError, OutputError
from ucat_twin.core.io import atomic_path
from ucat_twin.viz.lifetime import _prctl, critical_section, disown_process, own_process, set_parent_death_signal
from ucat_twin.viz.options import RenderOptions, frame_count
from ucat_twin.viz.yuv import i420_size, rgb_to_i420

__all__ = ["FFmpegWriter", "open_writer", "VideoRecorder", "RenderResult", "render_scenario"]

def _ffmpeg_preexec() -> None:  # pragma: no cover - runs in the forked child before exec
    os.setpgrp()
    set_parent_death_signal(signal.SIGKILL)


class FFmpegWriter:
    """Frames in, an H.264 MP4 out: ``append_data(frame)`` per (height, width, 3) uint8 frame, then
    :meth:`close` (waits for ffmpeg, raises OSError if it failed) or :meth:`abort` (kills it)."""

    def __init__(self, path: str | os.PathLike, options: RenderOptions):
        import imageio_ffmpeg

        o = options
        self.path = Path(path)
        self.size = (int(o.height), int(o.width))
        # frames converted here (I420 into this buffer) or by ffmpeg (RGB as they are)
        self._yuv = np.empty(i420_size(*self.size), dtype=np.uint8) if o.yuv == "render" else None
        threads = [] if int(o.encoder_threads) == 0 else ["-threads", str(int(o.encoder_threads))]
        self.cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-y",
            "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{o.width}x{o.height}",
            "-pix_fmt", "rgb24" if self._yuv is None else "yuv420p",
            "-r", str(int(o.fps)), "-i", "-", "-an",
            "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-v", "error",
            "-preset", str(o.preset), "-crf", str(int(o.crf)), *threads, "-movflags", "+faststart",
            str(self.path),
        ]
        self.frames = 0
        self.cpu_seconds: float | None = None
        """CPU seconds ffmpeg used (user + system), known once :meth:`close` has reaped it (Unix)."""
        self._p: subprocess.Popen | None = None
        self._err = tempfile.TemporaryFile()  # ffmpeg's messages (a file: a full pipe cannot block it)
        _prctl()  # load the C library now, not in the forked child
        # A stop (lifetime.stop_handler) waits until ffmpeg is started and registered, so that
        # exit_now always knows the process it must kill before the temporary file is deleted.
        with critical_section():
            self._p = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                       stderr=self._err, preexec_fn=_ffmpeg_preexec)
            own_process(self._p.pid)

    def append_data(self, frame: np.ndarray) -> None:
        if self._p is None:
            raise OSError(f"{self.path}: the video writer is closed")
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if frame.shape != self.size + (3,):
            raise ValueError(f"frame shape {frame.shape} differs from the writer's {self.size + (3,)}")
        data = frame if self._yuv is None else rgb_to_i420(frame, self._yuv)
        try:
            self._p.stdin.write(memoryview(data).cast("B"))
        except (BrokenPipeError, OSError) as err:
            msg = self._finish_error()
            raise OSError(f"ffmpeg stopped writing {self.path} ({msg or err})") from None
        self.frames += 1

    def _finish_error(self) -> str:
        p = self._p
        self._p = None
        if p is None:
            return ""
        try:
            p.kill()
        except OSError:
            pass
        p.wait()
        disown_process(p.pid)
        return self._message()

    def _message(self) -> str:
        try:
            self._err.seek(0)
            lines = self._err.read().decode(errors="replace").strip().splitlines()
            self._err.close()
        except (OSError, ValueError):
            return ""
        return lines[-1] if lines else ""

    def close(self) -> None:
        """End the stream and wait for ffmpeg to finish the file; OSError when ffmpeg failed."""
        p = self._p
        if p is None:
            return
        self._p = None
        try:
            try:
                p.stdin.close()  # end of stream: ffmpeg finishes the file
            except (BrokenPipeError, OSError):
                pass
            if hasattr(os, "wait4"):  # reaped here, with its own CPU time
                _, status, usage = os.wait4(p.pid, 0)
                p.returncode = os.waitstatus_to_exitcode(status)
                self.cpu_seconds = usage.ru_utime + usage.ru_stime
            else:  # pragma: no cover - not Unix
                p.wait()
        except BaseException:
            p.kill()
            p.wait()
            disown_process(p.pid)
            raise
        disown_process(p.pid)
        message = self._message()
        if p.returncode != 0:
            raise OSError(f"ffmpeg failed writing {self.path} (exit {p.returncode}: {message or 'no message'})")

    def abort(self) -> None:
        """Kill ffmpeg and wait until it is gone (so it can no longer write the file)."""
        p = self._p
        self._p = None
        if p is None:
            return
        try:
            p.kill()
        except OSError:
            pass
        try:
            p.stdin.close()
        except (OSError, ValueError):
            pass
        p.wait()
        disown_process(p.pid)
        self._message()

    def __del__(self):  # a writer dropped without close(): never leave ffmpeg running
        if getattr(self, "_p", None) is not None:
            try:
                self.abort()
            except Exception:  # noqa: BLE001 - interpreter shutdown
                pass

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()


def open_writer(path: Path, options: RenderOptions) -> FFmpegWriter:
    """An H.264 (libx264) yuv420p MP4 writer at the options' fps, crf and preset."""
    return FFmpegWriter(path, options)


class VideoRecorder:
    """An ``on_tick`` callback for :meth:`Simulation.run` that writes frames to an open writer:
    frame k is grabbed at the first tick with simulated time >= k / fps."""

    def __init__(self, sim, writer, options: RenderOptions | None = None, n_frames: int | None = None):
        from ucat_twin.viz.frames import FrameRenderer

        self.frames = FrameRenderer(sim, options)
        self.options = self.frames.options
        self.writer = writer
        self.n_frames = frame_count(sim.scenario.duration, self.options.fps) if n_frames is None else int(n_frames)
        self.written = 0
        self.render_seconds = 0.0
        self.encode_seconds = 0.0
        self(sim, observe=False)  # frame 0: the initial state

    def __call__(self, sim, observe: bool = True) -> None:
        if observe:
            self.frames.observe(sim)
        fps = self.options.fps
        while self.written < self.n_frames and float(sim.t) + 1e-9 >= self.written / fps:
            t0 = time.perf_counter()
            frame = self.frames.render(sim)
            t1 = time.perf_counter()
            self.writer.append_data(frame)
            self.encode_seconds += time.perf_counter() - t1
            self.render_seconds += t1 - t0
            self.written += 1

    def close(self) -> None:
        self.frames.close()


@dataclass
class RenderResult:
    """A finished render: the run's result (log, metrics, error), the video and timings."""

    run: Any  # ucat_twin.sim.loop.RunResult
    video: Path
    frames: int
    render_seconds: float
    encode_seconds: float
    wall_seconds: float

    @property
    def ok(self) -> bool:
        return self.run.error is None


@contextlib.contextmanager
def _announced_atomic_path(path: Path, on_temp):
    """:func:`ucat_twin.core.io.atomic_path` whose temporary name reaches ``on_temp`` before a
    stop (lifetime.stop_handler) can act: from before the file exists until it is announced."""
    section = critical_section().__enter__()
    try:
        with atomic_path(path) as tmp:
            if on_temp is not None:
                on_temp(tmp)
            section.release()
            yield tmp
    finally:
        section.release()


def render_scenario(scenario, video: str | os.PathLike, options: RenderOptions | None = None, *,
                    progress=None, sim=None, on_temp: Callable[[Path], None] | None = None) -> RenderResult:
    """Run ``scenario`` and write its MP4 to ``video`` (atomically: a temporary name beside it,
    renamed when complete). A PhysicsError stops the run; the video then ends at the failure and
    the result carries the error. ``progress``: a tqdm-like object updated once per tick (and with
    0 at each step of the start). ``on_temp(path)`` is called with the temporary file's name as
    soon as it exists (the render pool deletes it should the process have to be killed)."""
    from ucat_twin.sim.loop import Simulation

    video = Path(video)
    if video.suffix.lower() != ".mp4":
        raise ConfigError(f"video = {str(video)!r} is not allowed; it must be a path ending in .mp4")
    opts = (options or RenderOptions()).resolve(scenario)
    step = progress.update if progress is not None else (lambda n=0: None)
    if sim is None:
        sim = Simulation(scenario)
    step(0)
    t_start = time.perf_counter()
    try:
        with _announced_atomic_path(video, on_temp) as tmp:
            writer = open_writer(tmp, opts)
            try:
                rec = VideoRecorder(sim, writer, opts)
                try:
                    step(0)
                    result = sim.run(on_tick=rec, progress=progress)
                finally:
                    rec.close()
            except BaseException:
                writer.abort()  # ffmpeg killed and gone before the temporary file is deleted
                raise
            writer.close()
    except OSError as err:
        raise OutputError(f"video {str(video)!r}: cannot be written ({err})") from err
    return RenderResult(result, video, rec.written, rec.render_seconds, rec.encode_seconds,
                        time.perf_counter() - t_start)
