"""The one place OpenCV is imported, with a clear error when it is missing or of an untested major.

OpenCV is an optional dependency (`pip install '.[opencv]'`) so a Jetson can use its system OpenCV
(built with GStreamer) from a venv made with --system-site-packages. The detection core never imports it.
"""

from __future__ import annotations

import functools
from types import ModuleType

TESTED_MAJOR = 4


@functools.cache
def cv2() -> ModuleType:
    """Return the cv2 module, or raise ImportError saying how to install it (checked once: the per-frame
    path calls this)."""
    try:
        import cv2 as _cv2
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise ImportError(
            "OpenCV is not importable: install it with `pip install 'vospoof-companion[opencv]'`, or on a "
            "Jetson create the venv with --system-site-packages to use the system OpenCV"
        ) from e
    major = int(str(_cv2.__version__).split(".")[0])
    if major != TESTED_MAJOR:
        import logging

        logging.getLogger(__name__).warning(
            "OpenCV %s is installed; vospoof-companion is tested with %d.x", _cv2.__version__, TESTED_MAJOR
        )
    return _cv2
