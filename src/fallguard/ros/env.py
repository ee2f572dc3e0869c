"""Make the system's ROS 1 Python packages importable from fallguard's virtual environment.

Debian installs rospy, tf2_ros, message_filters and the message packages with apt into
the system Python's ``dist-packages``; fallguard lives in its own virtual environment
(same CPython 3.11 ABI). We *append* the ROS folders to ``sys.path`` so that the
environment's own numpy, OpenCV and PyYAML keep priority over the system's.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType

#: Where ROS 1 Python packages live: Debian's apt packages, then a ROS distro install.
DEFAULT_ROS_PYTHON_DIRS: tuple[str, ...] = (
    "/usr/lib/python3/dist-packages",
    "/opt/ros/noetic/lib/python3/dist-packages",
)

#: Environment variable with extra folders (``os.pathsep`` separated) to search first.
ROS_PYTHONPATH_ENV = "FALLGUARD_ROS_PYTHONPATH"


class RosUnavailableError(ImportError):
    """ROS 1 Python packages are not installed (``tools/install_system_deps.sh`` installs them)."""


def ros_python_dirs() -> list[str]:
    """The folders searched for rospy, in order (env override first)."""
    extra = [p for p in os.environ.get(ROS_PYTHONPATH_ENV, "").split(os.pathsep) if p]
    return [*extra, *DEFAULT_ROS_PYTHON_DIRS]


def import_rospy() -> ModuleType:
    """Import and return ``rospy``, appending the ROS package folders to ``sys.path`` if needed.

    Raises
    ------
    RosUnavailableError
        When rospy cannot be found in any of :func:`ros_python_dirs`.
    """
    try:
        return importlib.import_module("rospy")
    except ImportError:
        pass
    for folder in ros_python_dirs():
        if (Path(folder) / "rospy").is_dir() and folder not in sys.path:
            sys.path.append(folder)
    try:
        return importlib.import_module("rospy")
    except ImportError as exc:
        raise RosUnavailableError(
            f"rospy not found in {', '.join(ros_python_dirs())} ({exc}); "
            "run `sudo bash tools/install_system_deps.sh`"
        ) from exc
