"""``python -m usdface`` runs the command line."""

from .cli import main

main()
