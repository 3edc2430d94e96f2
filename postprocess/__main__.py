"""``python -m postprocess FILE...``: the ``fcm-post`` command."""
import sys

from .cli import main

sys.exit(main())
