"""``python -m fcm_petsc.bench``."""
import sys

from . import main

sys.exit(main())
