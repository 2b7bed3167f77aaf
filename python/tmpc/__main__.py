"""Entry point of ``python -m tmpc``; see :mod:`tmpc.cli`."""

from tmpc.cli import main

raise SystemExit(main())
