"""A fin-fault detector from the joints' tracking residuals (beyond the paper, which assumes the
fault is known).

Each fin's hinge is asked to follow Eq. 4, target_i(t) = A_f,i sin(omega t) + phi_f,i. The
residual r_i = wrap(measured angle - target) is watched with a windowed RMS over ``window``
seconds (default one flapping cycle, 2 pi / omega = 0.5 s). Fin i is declared faulty when

    RMS_i > threshold + relative_threshold * RMS of the commanded oscillation (A_i / sqrt 2)

holds for ``persistence`` seconds in a row, once its window is full. The relative part keeps a
healthy hinge with some servo lag (residual ~ 2 A sin(lag / 2)) from raising an alarm at large
amplitude; the absolute part catches a fin stuck away from its commanded zero-direction. A fin is
isolated by its own residual (each joint has its own encoder). At most ``max_faults`` fins are
declared (the allocation handles two).

What it cannot see:
- a *partial* fault (a fin that tracks its angle perfectly but gives less thrust): the residual is
  that of a healthy fin; only a wrench or motion observer could see it;
- a dead or stuck fin while it is asked for (almost) no oscillation at about the angle where it
  stopped: the residual is then ~0 until the allocation asks something else of it;
- faults shorter than ``persistence``, and, by design, anything in the first ``window`` seconds
  after a reset (the window must fill), so its detection delay is at least ``persistence`` (and
  ``window`` at the start of a run).
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.params import FIN_NAMES, FinParams, fin_index


def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (v < 0.0 if allow_zero else v <= 0.0):
        allowed = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ConfigError(f"{name} must be {allowed}, got {value!r}")
    return v


class FaultDetector:
    """Windowed-RMS + persistence detector on the four fins' tracking residuals.

    Call :meth:`update` once per control period with the time, the residuals (4,) rad and the
    commanded amplitudes (4,) rad; it returns the fins newly declared faulty at that tick.
    ``detected`` maps fin name -> detection time (s).
    """

    def __init__(self, *, dt: float = 0.01, window: float | None = None, threshold: float = 0.1,
                 relative_threshold: float = 0.5, persistence: float = 0.3, max_faults: int = 2,
                 fin: FinParams = FinParams()):
        self.dt = _positive("dt", dt)
        if window is None:
            window = 2.0 * math.pi / fin.omega
        self.window = _positive("window", window)
        self.threshold = _positive("threshold", threshold)
        self.relative_threshold = _positive("relative_threshold", relative_threshold, allow_zero=True)
        self.persistence = _positive("persistence", persistence, allow_zero=True)
        if not isinstance(max_faults, (int, np.integer)) or not 0 <= max_faults <= 4:
            raise ConfigError(f"max_faults must be an integer in 0..4, got {max_faults!r}")
        self.max_faults = int(max_faults)
        self.n_window = max(1, int(round(self.window / self.dt)))
        self.n_persist = max(1, int(round(self.persistence / self.dt)))
        self.reset()

    def reset(self) -> None:
        """Empty the windows; forget every detection."""
        self._r2 = np.zeros((self.n_window, 4))
        self._a2 = np.zeros((self.n_window, 4))
        self._count = np.zeros(4, dtype=int)  # samples in each fin's window
        self._above = np.zeros(4, dtype=int)  # consecutive ticks above the threshold
        self._k = 0
        self.detected: dict[str, float] = {}
        self.rms = np.zeros(4)
        self.limit = np.full(4, self.threshold)

    def clear(self, fin: str | None = None) -> None:
        """Forget the detection and window of ``fin`` (all fins if None), e.g. after a heal."""
        idx = range(4) if fin is None else [fin_index(fin)]
        for i in idx:
            self._r2[:, i] = 0.0
            self._a2[:, i] = 0.0
            self._count[i] = 0
            self._above[i] = 0
            self.detected.pop(FIN_NAMES[i], None)

    def update(self, t: float, residual, amplitude) -> tuple[str, ...]:
        """Feed one tick: ``residual`` (4,) rad (measured - target, wrapped here), ``amplitude``
        (4,) rad commanded. Returns the fins newly declared faulty (FR, RR, RL, FL order)."""
        # Per tick: the window sums stay NumPy reductions (the same as .mean(axis=0), which is
        # np.add.reduce / n); the per-fin arithmetic on 4 numbers is done on Python floats
        # (same values; NumPy's per-call cost dominates on such small arrays).
        r = [wrap_angle_float(v) for v in np.asarray(residual, dtype=float).reshape(4).tolist()]
        a = np.asarray(amplitude, dtype=float).reshape(4).tolist()
        n_w = self.n_window
        k = self._k % n_w
        self._r2[k] = [v * v for v in r]
        self._a2[k] = [v * v for v in a]
        self._k += 1
        count = [min(c + 1, n_w) for c in self._count.tolist()]
        self._count = np.array(count)
        rms = [math.sqrt(v) for v in (np.add.reduce(self._r2, axis=0) / n_w).tolist()]
        th, rel = self.threshold, self.relative_threshold
        limit = [th + rel * math.sqrt(v / 2.0) for v in (np.add.reduce(self._a2, axis=0) / n_w).tolist()]
        self.rms, self.limit = np.array(rms), np.array(limit)
        above = [c >= n_w and r_i > l_i for c, r_i, l_i in zip(count, rms, limit)]
        n_above = [n + 1 if ab else 0 for n, ab in zip(self._above.tolist(), above)]
        self._above = np.array(n_above)
        new = []
        for i in [i for i, n in enumerate(n_above) if n >= self.n_persist]:
            name = FIN_NAMES[i]
            if name in self.detected or len(self.detected) >= self.max_faults:
                continue
            self.detected[name] = float(t)
            new.append(name)
        return tuple(new)


__all__ = ["FaultDetector"]
