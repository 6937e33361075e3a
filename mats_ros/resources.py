"""Find the package's data (message schemas, configs, maps, weights) without the working directory.

Looks, in order: the source tree next to this package (a checkout or an editable install),
``<prefix>/share/mats_ros`` (a pip or colcon install), and the ament index (a ROS install).
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

PACKAGE = "mats_ros"


@lru_cache(maxsize=None)
def share_dir() -> Path:
    """The directory that holds ``msg_schemas/``, ``config/`` and ``launch/``."""
    candidates = [Path(__file__).resolve().parent.parent, Path(sys.prefix) / "share" / PACKAGE]
    for base in candidates:
        if (base / "msg_schemas").is_dir():
            return base
    try:
        from ament_index_python.packages import get_package_share_directory

        base = Path(get_package_share_directory(PACKAGE))
        if (base / "msg_schemas").is_dir():
            return base
    except Exception:  # noqa: BLE001 - ament index missing or package not registered
        pass
    raise FileNotFoundError(f"cannot find the {PACKAGE} share directory (looked in {[str(c) for c in candidates]} "
                            "and the ament index)")


def share_path(*parts: str) -> Path:
    """A file or directory under :func:`share_dir`, e.g. ``share_path('msg_schemas', 'move.json')``."""
    return share_dir().joinpath(*parts)
