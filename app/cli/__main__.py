"""``python -m app.cli`` is ``lsdp``."""

import sys

from app.cli import main

sys.exit(main())
