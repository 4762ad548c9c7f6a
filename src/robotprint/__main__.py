"""``python -m robotprint`` runs the command line."""

from robotprint.cli import main

main()
