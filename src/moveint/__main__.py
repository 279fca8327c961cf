"""``python -m moveint`` runs the ``moveint`` command (useful where the script is not on PATH)."""

from moveint.cli import main

raise SystemExit(main())
