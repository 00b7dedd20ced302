"""``python -m tograsp`` runs the command line."""

from tograsp.cli import main

raise SystemExit(main())
