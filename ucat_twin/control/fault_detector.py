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

Kernels: the detector is three compiled kernels over two packed rows; the class
validates and configures them, and the lockstep engine calls the same kernels over a batch axis.

Parameter row ``DET_P`` (float64 (DET_P_SIZE,) = (8,), never changed after construction):
  DP_DT = 0 (s), DP_WINDOW = 1 (s), DP_THRESHOLD = 2 (rad), DP_RELATIVE = 3 (-),
  DP_PERSISTENCE = 4 (s), DP_MAX_FAULTS = 5 (0..4), DP_N_WINDOW = 6 (samples,
  1..DET_MAX_WINDOW), DP_N_PERSIST = 7 (ticks, >= 1).
State row ``DET_S`` (float64 (DET_S_SIZE,) = (4126,)):
  DS_SLOT = 0        ring slot the next sample goes to (0..n_window-1)
  DS_COUNT = 1 (4)   samples in each fin's window (0..n_window)
  DS_ABOVE = 5 (4)   consecutive ticks above the limit, per fin
  DS_RMS = 9 (4)     windowed RMS of the residual (rad) at the last update
  DS_LIMIT = 13 (4)  threshold + relative_threshold * A_rms (rad) at the last update
  DS_DETECTED = 17 (4)  1.0 for a fin declared faulty, else 0.0
  DS_DET_T = 21 (4)  its detection time (s)
  DS_DET_SEQ = 25 (4) its rank in detection order (1, 2, ...; orders ``detected``)
  DS_SEQ = 29        detections so far (the last rank given)
  DS_R2 = 30 (4 * DET_MAX_WINDOW)  ring of squared residuals, slot-major: [slot * 4 + fin]
  DS_A2 = 30 + 4 * DET_MAX_WINDOW (4 * DET_MAX_WINDOW)  ring of squared commanded amplitudes
Only the first n_window slots of the rings are used. Kernels (fins FR, RR, RL, FL = 0..3):
  ``detector_reset_kernel(p, s)``                  = :meth:`FaultDetector.reset`
  ``detector_clear_kernel(p, s, fin)``             = :meth:`FaultDetector.clear` (fin < 0: all)
  ``detector_update_kernel(p, s, t, residual(4,), amplitude(4,), fired_out(4,)) -> int``
      = :meth:`FaultDetector.update`: the residual is wrapped to [-pi, pi) here (the controller
      passes it wrapped already, as it always has; the second wrap is kept for identical
      numbers); fired_out[i] = 1.0 for each fin newly declared faulty (else 0.0), at most
      max_faults declared in all, lowest fin first; returns how many fired.
The window sums are recomputed each tick over the ring in slot order (0..n_window-1, as
NumPy's reduce over axis 0 did), not kept as running sums, so no round-off accumulates.
"""

from __future__ import annotations

import math

from collections.abc import Iterator, MutableMapping

import numpy as np

from ucat_twin.core.errors import ConfigError
from ucat_twin.core.jit import njit
from ucat_twin.core.kinematics import wrap_angle_float
from ucat_twin.core.layout import Layout
from ucat_twin.core.params import FIN_NAMES, FinParams, fin_index
from ucat_twin.core.robot import N_FINS

DET_MAX_WINDOW = 512
"""Most samples in a window (window / dt, rounded): 5.12 s at the paper's 10 ms control period;
with the default one-cycle window 0.5 s, a control period down to about 1 ms."""

DET_P = Layout(("dt", 1), ("window", 1), ("threshold", 1), ("relative_threshold", 1), ("persistence", 1),
               ("max_faults", 1), ("n_window", 1), ("n_persist", 1))
DP_DT = DET_P.offset("dt")
DP_WINDOW = DET_P.offset("window")
DP_THRESHOLD = DET_P.offset("threshold")
DP_RELATIVE = DET_P.offset("relative_threshold")
DP_PERSISTENCE = DET_P.offset("persistence")
DP_MAX_FAULTS = DET_P.offset("max_faults")
DP_N_WINDOW = DET_P.offset("n_window")
DP_N_PERSIST = DET_P.offset("n_persist")
DET_P_SIZE = DET_P.size

DET_S = Layout(("slot", 1), ("count", 4), ("above", 4), ("rms", 4), ("limit", 4), ("detected", 4), ("det_t", 4),
               ("det_seq", 4), ("seq", 1), ("r2", 4 * DET_MAX_WINDOW), ("a2", 4 * DET_MAX_WINDOW))
DS_SLOT = DET_S.offset("slot")
DS_COUNT = DET_S.offset("count")
DS_ABOVE = DET_S.offset("above")
DS_RMS = DET_S.offset("rms")
DS_LIMIT = DET_S.offset("limit")
DS_DETECTED = DET_S.offset("detected")
DS_DET_T = DET_S.offset("det_t")
DS_DET_SEQ = DET_S.offset("det_seq")
DS_SEQ = DET_S.offset("seq")
DS_R2 = DET_S.offset("r2")
DS_A2 = DET_S.offset("a2")
DET_S_SIZE = DET_S.size



def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (v < 0.0 if allow_zero else v <= 0.0):
        allowed = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ConfigError(f"{name} must be {allowed}, got {value!r}")
    return v


# -- kernels ------------------------------------------------------------------------------------
@njit
def detector_reset_kernel(p, s):
    """Empty the windows; forget every detection (rms 0, limit = threshold)."""
    for j in range(DET_S_SIZE):
        s[j] = 0.0
    for i in range(N_FINS):
        s[DS_LIMIT + i] = p[DP_THRESHOLD]


@njit
def detector_clear_kernel(p, s, fin):
    """Forget the detection and the window of fin ``fin`` (0..3; all fins when fin < 0)."""
    n_w = int(p[DP_N_WINDOW])
    lo, hi = (0, 4) if fin < 0 else (fin, fin + 1)
    for i in range(lo, hi):
        for j in range(n_w):
            s[DS_R2 + 4 * j + i] = 0.0
            s[DS_A2 + 4 * j + i] = 0.0
        s[DS_COUNT + i] = 0.0
        s[DS_ABOVE + i] = 0.0
        s[DS_DETECTED + i] = 0.0
        s[DS_DET_T + i] = 0.0
        s[DS_DET_SEQ + i] = 0.0


@njit
def detector_update_kernel(p, s, t, residual, amplitude, fired_out):
    """One control tick (module docstring): residuals (4,) rad, commanded amplitudes (4,) rad;
    writes fired_out (4,) and returns the number of fins newly declared faulty."""
    n_w = int(p[DP_N_WINDOW])
    k = int(s[DS_SLOT])
    for i in range(N_FINS):
        r = wrap_angle_float(residual[i])
        s[DS_R2 + 4 * k + i] = r * r
        a = amplitude[i]
        s[DS_A2 + 4 * k + i] = a * a
    s[DS_SLOT] = float((k + 1) % n_w)
    th = p[DP_THRESHOLD]
    rel = p[DP_RELATIVE]
    n_detected = 0
    for i in range(N_FINS):
        if s[DS_DETECTED + i] != 0.0:
            n_detected += 1
    # window sums in slot order (as np.add.reduce(ring, axis=0)), the four fins side by side
    r0 = r1 = r2 = r3 = 0.0
    a0 = a1 = a2 = a3 = 0.0
    for j in range(n_w):
        b = DS_R2 + 4 * j
        r0 += s[b]
        r1 += s[b + 1]
        r2 += s[b + 2]
        r3 += s[b + 3]
        b = DS_A2 + 4 * j
        a0 += s[b]
        a1 += s[b + 1]
        a2 += s[b + 2]
        a3 += s[b + 3]
    n_fired = 0
    for i in range(N_FINS):
        c = s[DS_COUNT + i] + 1.0
        if c > n_w:
            c = float(n_w)
        s[DS_COUNT + i] = c
        sr = r0 if i == 0 else (r1 if i == 1 else (r2 if i == 2 else r3))
        sa = a0 if i == 0 else (a1 if i == 1 else (a2 if i == 2 else a3))
        rms = math.sqrt(sr / n_w)
        limit = th + rel * math.sqrt((sa / n_w) / 2.0)
        s[DS_RMS + i] = rms
        s[DS_LIMIT + i] = limit
        if c >= n_w and rms > limit:
            s[DS_ABOVE + i] += 1.0
        else:
            s[DS_ABOVE + i] = 0.0
        fired_out[i] = 0.0
        if (s[DS_ABOVE + i] >= p[DP_N_PERSIST] and s[DS_DETECTED + i] == 0.0
                and n_detected < p[DP_MAX_FAULTS]):
            s[DS_SEQ] += 1.0
            s[DS_DETECTED + i] = 1.0
            s[DS_DET_T + i] = t
            s[DS_DET_SEQ + i] = s[DS_SEQ]
            fired_out[i] = 1.0
            n_detected += 1
            n_fired += 1
    return n_fired


# -- the configuring class ---------------------------------------------------------------------------
class _Detections(MutableMapping):
    """``FaultDetector.detected``: fin name -> detection time (s), in detection order, read from
    and written to the detector's state row (a live view, not a copy)."""

    def __init__(self, det: "FaultDetector"):
        self._det = det

    def _fins(self) -> list[int]:
        s = self._det.state
        on = [i for i in range(N_FINS) if s[DS_DETECTED + i] != 0.0]
        return sorted(on, key=lambda i: (s[DS_DET_SEQ + i], i))

    def __getitem__(self, name: str) -> float:
        i = fin_index(name) if name in FIN_NAMES else -1
        if i < 0 or self._det.state[DS_DETECTED + i] == 0.0:
            raise KeyError(name)
        return float(self._det.state[DS_DET_T + i])

    def __setitem__(self, name: str, t: float) -> None:
        """Record fin ``name`` as detected at ``t`` (the controller keeps a detection over a
        reset this way); it counts toward max_faults, as a detection of the detector's own."""
        if name not in FIN_NAMES:
            raise KeyError(name)
        s, i = self._det.state, fin_index(name)
        if s[DS_DETECTED + i] == 0.0:
            s[DS_SEQ] += 1.0
            s[DS_DET_SEQ + i] = s[DS_SEQ]
            s[DS_DETECTED + i] = 1.0
        s[DS_DET_T + i] = float(t)

    def __delitem__(self, name: str) -> None:
        if name not in self:
            raise KeyError(name)
        s, i = self._det.state, fin_index(name)
        s[DS_DETECTED + i] = s[DS_DET_T + i] = s[DS_DET_SEQ + i] = 0.0

    def __contains__(self, name) -> bool:
        return name in FIN_NAMES and self._det.state[DS_DETECTED + fin_index(name)] != 0.0

    def __iter__(self) -> Iterator[str]:
        return iter([FIN_NAMES[i] for i in self._fins()])

    def __len__(self) -> int:
        return len(self._fins())

    def __repr__(self) -> str:
        return repr(dict(self.items()))


class FaultDetector:
    """Windowed-RMS + persistence detector on the four fins' tracking residuals.

    Call :meth:`update` once per control period with the time, the residuals (4,) rad and the
    commanded amplitudes (4,) rad; it returns the fins newly declared faulty at that tick.
    ``detected`` maps fin name -> detection time (s) (a live view of the state row).

    ``params`` (DET_P_SIZE,) and ``state`` (DET_S_SIZE,) are the kernels' rows (module
    docstring); :meth:`adopt` moves them into views of the engine's stacked arrays.
    """

    def __init__(self, *, dt: float = 0.01, window: float | None = None, threshold: float = 0.1,
                 relative_threshold: float = 0.5, persistence: float = 0.3, max_faults: int = 2,
                 fin: FinParams = FinParams()):
        dt = _positive("dt", dt)
        if window is None:
            window = 2.0 * math.pi / fin.omega
        window = _positive("window", window)
        threshold = _positive("threshold", threshold)
        relative_threshold = _positive("relative_threshold", relative_threshold, allow_zero=True)
        persistence = _positive("persistence", persistence, allow_zero=True)
        if not isinstance(max_faults, (int, np.integer)) or not 0 <= max_faults <= 4:
            raise ConfigError(f"max_faults must be an integer in 0..4, got {max_faults!r}")
        n_window = max(1, int(round(window / dt)))
        n_persist = max(1, int(round(persistence / dt)))
        if n_window > DET_MAX_WINDOW:
            raise ConfigError(
                f"window must span at most {DET_MAX_WINDOW} control periods (window <= "
                f"{DET_MAX_WINDOW * dt:g} s at dt = {dt:g} s), got {window:g} s = {n_window} periods"
            )
        self.params = DET_P.pack(dt=dt, window=window, threshold=threshold, relative_threshold=relative_threshold,
                                 persistence=persistence, max_faults=int(max_faults), n_window=n_window,
                                 n_persist=n_persist)
        self.state = DET_S.zeros()
        self._fired = np.zeros(4)
        self._residual = np.zeros(4)
        self._amplitude = np.zeros(4)
        self.reset()

    # -- configuration (read from the parameter row) --------------------------------------------
    @property
    def dt(self) -> float:
        return float(self.params[DP_DT])

    @property
    def window(self) -> float:
        return float(self.params[DP_WINDOW])

    @property
    def threshold(self) -> float:
        return float(self.params[DP_THRESHOLD])

    @property
    def relative_threshold(self) -> float:
        return float(self.params[DP_RELATIVE])

    @property
    def persistence(self) -> float:
        return float(self.params[DP_PERSISTENCE])

    @property
    def max_faults(self) -> int:
        return int(self.params[DP_MAX_FAULTS])

    @property
    def n_window(self) -> int:
        return int(self.params[DP_N_WINDOW])

    @property
    def n_persist(self) -> int:
        return int(self.params[DP_N_PERSIST])

    # -- state (read from the state row) ---------------------------------------------------------
    @property
    def rms(self) -> np.ndarray:
        """(4,) rad: each fin's windowed residual RMS at the last update (a copy)."""
        return self.state[DS_RMS:DS_RMS + 4].copy()

    @property
    def limit(self) -> np.ndarray:
        """(4,) rad: each fin's alarm limit at the last update (a copy)."""
        return self.state[DS_LIMIT:DS_LIMIT + 4].copy()

    @property
    def detected(self) -> _Detections:
        """fin -> detection time (s), in detection order; writable (a live view of the state)."""
        return _Detections(self)

    @detected.setter
    def detected(self, value) -> None:
        view = _Detections(self)
        items = list(dict(value).items())
        view.clear()
        for name, t in items:
            view[name] = t

    def adopt(self, params_view: np.ndarray, state_view: np.ndarray) -> None:
        """Copy the rows into ``params_view`` (DET_P_SIZE,) and ``state_view`` (DET_S_SIZE,)
        (float64, e.g. rows of the engine's (N, size) arrays) and use those from now on."""
        for name, view, size in (("params_view", params_view, DET_P_SIZE), ("state_view", state_view, DET_S_SIZE)):
            if not isinstance(view, np.ndarray) or view.dtype != np.float64 or view.shape != (size,):
                raise ValueError(f"FaultDetector.adopt: {name} must be a float64 ({size},) array, got "
                                 f"{getattr(view, 'dtype', type(view).__name__)} {getattr(view, 'shape', '')}")
        params_view[:] = self.params
        state_view[:] = self.state
        self.params, self.state = params_view, state_view

    # -- per tick -------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Empty the windows; forget every detection."""
        detector_reset_kernel(self.params, self.state)

    def clear(self, fin: str | None = None) -> None:
        """Forget the detection and window of ``fin`` (all fins if None), e.g. after a heal."""
        detector_clear_kernel(self.params, self.state, -1 if fin is None else fin_index(fin))

    def update(self, t: float, residual, amplitude) -> tuple[str, ...]:
        """Feed one tick: ``residual`` (4,) rad (measured - target, wrapped here), ``amplitude``
        (4,) rad commanded. Returns the fins newly declared faulty (FR, RR, RL, FL order)."""
        self._residual[:] = np.asarray(residual, dtype=float).reshape(4)
        self._amplitude[:] = np.asarray(amplitude, dtype=float).reshape(4)
        n = detector_update_kernel(self.params, self.state, float(t), self._residual, self._amplitude, self._fired)
        if n == 0:
            return ()
        return tuple(FIN_NAMES[i] for i in range(N_FINS) if self._fired[i] != 0.0)


__all__ = ["FaultDetector", "DET_MAX_WINDOW", "DET_P", "DET_P_SIZE", "DET_S", "DET_S_SIZE", "DP_DT", "DP_WINDOW",
           "DP_THRESHOLD", "DP_RELATIVE", "DP_PERSISTENCE", "DP_MAX_FAULTS", "DP_N_WINDOW", "DP_N_PERSIST",
           "DS_SLOT", "DS_COUNT", "DS_ABOVE", "DS_RMS", "DS_LIMIT", "DS_DETECTED", "DS_DET_T", "DS_DET_SEQ",
           "DS_SEQ", "DS_R2", "DS_A2", "detector_reset_kernel", "detector_clear_kernel", "detector_update_kernel"]
