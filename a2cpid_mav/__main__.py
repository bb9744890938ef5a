"""``python -m a2cpid_mav`` is ``a2cpid-mav``."""

from a2cpid_mav.cli import entry_point

entry_point()
