"""OpenCV, the optional dependency of the onboard camera and of drawing the floor markers from
OpenCV's dictionary (the ``camera`` extra, ``opencv-python-headless``): imported on first use only,
so the default install and every run without a camera never load it."""

from __future__ import annotations

from ucat_twin.core.errors import ConfigError

__all__ = ["require_cv2"]

_CV2 = None


def require_cv2(what: str = "the onboard camera"):
    """OpenCV's ``cv2`` module (imported on first use); ConfigError in one line when it is missing."""
    global _CV2
    if _CV2 is None:
        try:
            import cv2  # noqa: PLC0415 (optional dependency, imported when a camera is asked for)
        except ImportError:
            raise ConfigError(f"OpenCV is not installed, and {what} needs it; allowed: install the camera extra "
                              f"(pip install 'ucat-twin[camera]', i.e. opencv-python-headless)") from None
        if not hasattr(cv2, "aruco") or not hasattr(cv2.aruco, "ArucoDetector"):
            raise ConfigError(f"OpenCV {getattr(cv2, '__version__', '?')} has no cv2.aruco.ArucoDetector, and {what} "
                              f"needs it; allowed: opencv-python-headless >= 4.7")
        _CV2 = cv2
    return _CV2
