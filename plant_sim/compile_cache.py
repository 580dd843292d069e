"""Where numba keeps the compiled kernels: a directory keyed by the sources of both packages.

numba checks a cached function against its own file only. The kernels call each other across
files (the closed loop inlines the controllers, the integrators inline the rig's derivative), so
an edit of ``rig_model.py`` would leave the integrators' cached code, with the old physics
inlined, in use. Keying the cache directory by a digest of every source file of ``plant_sim`` and
``pneumatic_arc`` makes any edit a fresh cache (compiled again on first use, about 15 s). A
``NUMBA_CACHE_DIR`` the user set is left alone.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

PACKAGES = ('plant_sim', 'pneumatic_arc')
KEEP = 6
"""Caches of other sources that :func:`prune` keeps (the newest): another checkout, a branch."""


def source_digest(root: Path) -> str:
    """Digest of the Python sources of :data:`PACKAGES` under ``root`` (names and contents)."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((root / package).rglob('*.py')):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_directory(root: Path) -> Path:
    """``$XDG_CACHE_HOME/pneumatic_arc/numba-<digest>`` (``~/.cache`` by default)."""
    base = Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache')
    return base / 'pneumatic_arc' / f'numba-{source_digest(root)}'


def default_directory() -> Path:
    """The cache directory of the sources this module was imported from (the checkout's or the
    installed copy's)."""
    return cache_directory(Path(__file__).resolve().parents[1])


def prune(current: Path, keep: int = KEEP) -> tuple[int, int]:
    """Remove the caches beside ``current`` but the ``keep`` most recently written: every edit of
    the sources starts a new one (3-4 MB), which nothing uses once the edit is made again.
    ``current`` is never removed. Returns (caches removed, bytes freed)."""
    others = sorted((d for d in current.parent.glob('numba-*') if d.is_dir() and d != current),
                    key=lambda d: d.stat().st_mtime, reverse=True)
    removed = freed = 0
    for old in others[keep:]:
        size = sum(f.stat().st_size for f in old.rglob('*') if f.is_file())
        shutil.rmtree(old, ignore_errors=True)
        if not old.exists():
            removed, freed = removed + 1, freed + size
    return removed, freed


def configure() -> None:
    """Point numba's cache at :func:`cache_directory` before any kernel is defined (both packages'
    ``__init__`` call this first)."""
    if os.environ.get('NUMBA_CACHE_DIR'):
        return
    import numba

    if getattr(numba.config, '_pneumatic_arc_cache', False):
        return
    numba.config.CACHE_DIR = str(default_directory())  # type: ignore[attr-defined]
    numba.config._pneumatic_arc_cache = True  # type: ignore[attr-defined]
