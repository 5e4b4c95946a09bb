"""`python -m harness` is the `hdtc` command."""
import sys

from .cli import main

sys.exit(main())
