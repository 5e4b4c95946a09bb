"""`python -m hdtc` is the `hdtc` command."""
import sys

from .cli import main

sys.exit(main())
