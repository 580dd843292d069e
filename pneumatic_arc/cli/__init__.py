"""``pneumatic-arc``, the command line (``pneumatic_arc.cli.main``)."""

from pneumatic_arc.cli.main import main

__all__ = ['main']
