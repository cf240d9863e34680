"""``python -m vegbake`` runs the command line."""

from .cli import main

main()
