"""``python -m a2cpid_mav`` is ``a2cpid-mav``."""

import sys

from a2cpid_mav.cli import main

sys.exit(main())
