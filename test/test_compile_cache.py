"""Where the compiled kernels are cached, and which caches of older sources are removed."""

from __future__ import annotations

import os
from pathlib import Path

from plant_sim import compile_cache


def _package_tree(root: Path, text: str) -> None:
    for package in compile_cache.PACKAGES:
        (root / package).mkdir(parents=True, exist_ok=True)
        (root / package / 'a.py').write_text(text)


def test_any_edit_of_either_package_is_a_new_cache_directory(tmp_path: Path) -> None:
    _package_tree(tmp_path, 'x = 1\n')
    first = compile_cache.source_digest(tmp_path)
    assert compile_cache.source_digest(tmp_path) == first
    (tmp_path / 'plant_sim' / 'a.py').write_text('x = 2\n')
    assert compile_cache.source_digest(tmp_path) != first


def test_prune_keeps_the_current_cache_and_the_newest_others(tmp_path: Path) -> None:
    current = tmp_path / 'numba-current'
    current.mkdir()
    (current / 'k.nbi').write_bytes(b'0' * 10)
    os.utime(current, (0, 0))  # the oldest of all: kept all the same
    for age in range(9):
        old = tmp_path / f'numba-{age}'
        old.mkdir()
        (old / 'k.nbc').write_bytes(b'0' * 100)
        os.utime(old, (1e9 - age * 1e5, 1e9 - age * 1e5))  # numba-0 the newest
    (tmp_path / 'notes.txt').write_text('not a cache')
    removed, freed = compile_cache.prune(current, keep=6)
    assert (removed, freed) == (3, 300)
    left = sorted(d.name for d in tmp_path.iterdir())
    assert left == ['notes.txt', 'numba-0', 'numba-1', 'numba-2', 'numba-3', 'numba-4', 'numba-5', 'numba-current']
    assert compile_cache.prune(current, keep=6) == (0, 0)
