"""``python -m taichi_mr``: the same as the ``taichi-mr`` command."""

from .cli import main

raise SystemExit(main())
