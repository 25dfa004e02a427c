"""codesign: co-design robot morphologies with their controllers.

Importing the package is cheap: the heavy layers (``codesign.sim`` with MuJoCo, the Ray
executor) are only imported when used.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("codesign")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
