"""Where a command writes (a directory, a file, a figure, a bag), checked before any work starts.

Each check answers a path that cannot be written with one sentence naming the option and the
path (a :class:`~pneumatic_arc.cli.common.UserError`, exit 2): a file where a directory goes, a
directory where a file goes, a parent that is a file, a place nothing can be created in
(``/proc``, a read-only mount), a figure format matplotlib does not write. Nothing is created by
the checks themselves (a probe directory is made and removed again).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from pneumatic_arc.cli.common import UserError


def _existing_ancestor(path: Path) -> Path:
    """The nearest of ``path``'s parents that exists."""
    for parent in path.absolute().parents:
        if parent.exists():
            return parent
    return Path('/')


def _creatable_in(where: Path, flag: str, given: str) -> None:
    """A directory can be made in ``where`` (which exists), or one sentence why not."""
    if not where.is_dir():
        msg = f'{flag} {given}: {where} is not a directory, so nothing can be created in it.'
        raise UserError(msg)
    try:
        Path(tempfile.mkdtemp(prefix='.pneumatic_arc_probe_', dir=where)).rmdir()
    except OSError as exc:
        msg = f'{flag} {given}: nothing can be created in {where} ({exc.strerror or exc}).'
        raise UserError(msg) from None


def output_directory(given: str, flag: str) -> Path:
    """A directory the command writes into, made if missing."""
    path = Path(given)
    if path.exists() and not path.is_dir():
        msg = f'{flag} {given}: that is a file; give a directory (it is made if it does not exist).'
        raise UserError(msg)
    _creatable_in(path if path.is_dir() else _existing_ancestor(path), flag, given)
    return path


def output_file(given: str, flag: str, *, example: str) -> Path:
    """A file the command writes (its directory made if missing); ``example`` names one for the message."""
    path = Path(given)
    if path.is_dir():
        msg = f'{flag} {given}: that is a directory; give a file name, such as {path / example}.'
        raise UserError(msg)
    _creatable_in(path.parent if path.parent.is_dir() else _existing_ancestor(path), flag, given)
    return path


def figure_file(given: str, flag: str) -> Path:
    """A figure file: :func:`output_file` in a format matplotlib writes (by its suffix)."""
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(given).suffix.lstrip('.').lower()
    if suffix not in formats:
        what = f'a .{suffix} figure' if suffix else 'a figure without a suffix'
        msg = (f'{flag} {given}: matplotlib cannot write {what}; end the name in .png (or .'
               f'{", .".join(sorted(f for f in formats if f != "png"))}).')
        raise UserError(msg)
    return output_file(given, flag, example='figure.png')


def new_bag_directory(given: str, flag: str) -> Path:
    """A bag directory a session creates: it must not exist, and its parent must be makable."""
    path = Path(given)
    if path.exists() or path.is_symlink():
        msg = f'{flag} {given} exists already, not overwriting; choose another {flag} directory.'
        raise UserError(msg)
    _creatable_in(_existing_ancestor(path), flag, given)
    return path
