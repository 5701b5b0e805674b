"""The onboard camera as a picture-in-picture of a video frame (``render --onboard``): what the
robot's camera sees (:class:`ucat_twin.plant.camera.CameraSensor`, the scenario's
``[sensors.camera]``), with every detected marker outlined in green and its id, and a line
under it: markers detected and the fix's horizontal error against the truth.

The inset is refreshed at the camera's 10 Hz (:data:`INSET_RATE`: between refreshes a video frame
shows the last camera image, as the robot would have it), scaled to :data:`INSET_HEIGHT` of the
frame's height and put in the frame's bottom-right corner. It only reads the simulation (the
sensor renders its own copy of the model), so a video with the inset has the run's numbers. Off by
default: it needs OpenCV (the ``camera`` extra) and costs a camera render and a detection per
refresh.
"""

from __future__ import annotations

import math

import numpy as np

from ucat_twin.core.errors import ConfigError

__all__ = ["INSET_RATE", "INSET_HEIGHT", "OnboardInset"]

INSET_RATE = 10.0
"""Hz, how often the inset's camera image is refreshed (the paper's camera rate)."""
INSET_HEIGHT = 0.34
"""The inset's height as a fraction of the frame's."""
_OUTLINE_RGB = (40, 230, 60)


class OnboardInset:
    """Draws the onboard camera's view into video frames of ``height`` x ``width`` px."""

    def __init__(self, sim, width: int, height: int):
        from ucat_twin.plant.camera import CameraSensor
        from ucat_twin.plant.opencv import require_cv2

        self._cv2 = require_cv2("the onboard picture-in-picture (render --onboard)")
        sc = sim.scenario
        try:
            self.camera = CameraSensor(sim.twin.model, sc.sensors.camera, seed=sc.seed)
        except ConfigError as e:
            raise ConfigError(f"--onboard: {e}") from None
        p = sc.sensors.camera
        self.h = max(16, int(round(height * INSET_HEIGHT)))
        self.w = max(16, int(round(self.h * p.width / p.height)))
        if self.w > width - 8:
            self.w = width - 8
            self.h = max(16, int(round(self.w * p.height / p.width)))
        self._next_t = -math.inf
        self._image: np.ndarray | None = None

    def _refresh(self, sim) -> None:
        cv2 = self._cv2
        cam = self.camera
        grey = cam.render(sim.twin.data)
        corners, ids = cam.detect(grey)
        fix = cam.solve(corners, ids, sim.t)
        rgb = cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)
        scale = self.w / grey.shape[1]
        rgb = cv2.resize(rgb, (self.w, self.h), interpolation=cv2.INTER_AREA)
        thick = max(1, int(round(self.h / 160)))
        if ids is not None:
            for c, i in zip(corners, ids.ravel()):
                q = np.rint(c.reshape(4, 2) * scale).astype(np.int32)
                cv2.polylines(rgb, [q], True, _OUTLINE_RGB, thick, cv2.LINE_AA)
                cv2.putText(rgb, str(int(i)), tuple(int(v) for v in q.mean(axis=0)), cv2.FONT_HERSHEY_SIMPLEX,
                            0.3 * self.h / 160, _OUTLINE_RGB, 1, cv2.LINE_AA)
        n = 0 if ids is None else len(ids)
        eta = sim.twin.true_state().eta
        text = f"onboard: {n} markers, " + ("no fix" if fix is None else
                                            f"fix error {1e3 * math.hypot(fix.x - eta[0], fix.y - eta[1]):.1f} mm")
        cv2.rectangle(rgb, (0, self.h - int(0.13 * self.h)), (self.w, self.h), (0, 0, 0), -1)
        cv2.putText(rgb, text, (4, self.h - int(0.035 * self.h)), cv2.FONT_HERSHEY_SIMPLEX, 0.36 * self.h / 160,
                    (255, 255, 255), 1, cv2.LINE_AA)
        self._image = rgb

    def draw(self, frame: np.ndarray, sim) -> None:
        """Put the inset into ``frame`` (RGB uint8, changed in place), refreshing the camera image
        when a camera period has passed since the last refresh."""
        t = float(sim.t)
        if self._image is None or t + 1e-9 >= self._next_t:
            self._refresh(sim)
            self._next_t = t + 1.0 / INSET_RATE
        fh, fw = frame.shape[:2]
        b = 2
        y0, x0 = fh - self.h - 4, fw - self.w - 4
        frame[y0 - b:y0 + self.h + b, x0 - b:x0 + self.w + b] = 255
        frame[y0:y0 + self.h, x0:x0 + self.w] = self._image

    def close(self) -> None:
        self.camera.close()
