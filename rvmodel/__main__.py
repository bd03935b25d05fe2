"""``python -m rvmodel``: the command line (see :mod:`rvmodel.cli`)."""

from .cli import main

raise SystemExit(main())
