"""``python -m tinyoraac.data``: the command line of the datasets (cli.py)."""
from .cli import main

raise SystemExit(main())
