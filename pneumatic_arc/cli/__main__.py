"""``python -m pneumatic_arc.cli``."""

from pneumatic_arc.cli.main import main

raise SystemExit(main())
