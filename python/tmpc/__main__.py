"""``python -m tmpc`` forwards to the studies' command line (``python -m tmpc_studies``), which is
the separate package in the repository's ``studies/`` directory."""

import sys

try:
    from tmpc_studies.cli import main
except ImportError:
    print(
        "python -m tmpc: the command line is in the studies package; install it with "
        "`pip install ./studies` (from the repository root) and run `python -m tmpc_studies`",
        file=sys.stderr,
    )
    sys.exit(2)

sys.exit(main())
