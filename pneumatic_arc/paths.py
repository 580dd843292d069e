"""Where the package's data lives: the source tree when run from a checkout, else the install.

From a checkout (``config/`` beside the package) the files are used in place; from a colcon
install they are found under ``share/`` through the ament index.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

SOURCE_ROOT = Path(__file__).resolve().parents[1]


def _share(package: str) -> Path | None:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        return None


@cache
def config_dir() -> Path:
    """``config/`` of the checkout, or ``share/pneumatic_arc/config`` of the install."""
    local = SOURCE_ROOT / 'config'
    if local.is_dir():
        return local
    share = _share('pneumatic_arc')
    return share / 'config' if share is not None else local


def from_checkout() -> bool:
    """True when the package runs from a source checkout (its ``config/`` used in place), False
    when it runs from an install, whose ``share/`` a rebuild replaces."""
    return config_dir() == SOURCE_ROOT / 'config'


@cache
def msg_dir() -> Path:
    """The ``.msg`` files of pneumatic_arc_msgs (checkout or install)."""
    local = SOURCE_ROOT / 'msg_defs' / 'msg'
    if local.is_dir():
        return local
    share = _share('pneumatic_arc_msgs')
    return share / 'msg' if share is not None else local
