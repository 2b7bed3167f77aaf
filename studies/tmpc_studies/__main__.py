"""Entry point of ``python -m tmpc_studies``; see :mod:`tmpc_studies.cli`."""

from tmpc_studies.cli import main

raise SystemExit(main())
