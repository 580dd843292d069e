"""Point the ROS 2 wheels' CMake export files at this virtual environment.

The ``ros-jazzy-*`` wheels were built under ``/opt/python/cp311-cp311`` and their
``share/**/cmake/*.cmake`` files (and ament ``parent_prefix_path`` markers) still name
that prefix; the rosidl generators stop when CMake cannot find those paths. This rewrites
them to the running interpreter's include directory, numpy's include directory and the
venv prefix. Idempotent: a second run finds nothing to change and says so.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PREFIX = '/opt/python/cp311-cp311'


def replacements() -> list[tuple[str, str]]:
    """Most specific first, so the bare prefix is rewritten last."""
    return [
        (f'{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include', numpy.get_include()),
        (f'{BUILD_PREFIX}/include/python3.11', sysconfig.get_paths()['include']),
        (BUILD_PREFIX, sys.prefix),
    ]


def main() -> int:
    share = Path(sys.prefix) / 'share'
    if not share.is_dir():
        print(f'fix_wheel_cmake: {share} does not exist; install the ros-jazzy wheels first.')
        return 2
    changed = 0
    for path in share.rglob('*'):
        if not path.is_file() or path.stat().st_size > 2_000_000:
            continue
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        if BUILD_PREFIX not in text:
            continue
        for old, new in replacements():
            text = text.replace(old, new)
        path.write_text(text)
        changed += 1
    print(f'fix_wheel_cmake: rewrote {changed} file(s) under {share}' if changed
          else 'fix_wheel_cmake: nothing to rewrite')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
