"""``python -m strawpick``: the same as the ``strawpick`` console script."""

from strawpick.cli import main

raise SystemExit(main())
