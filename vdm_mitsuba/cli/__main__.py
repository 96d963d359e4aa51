"""``python -m vdm_mitsuba.cli``: the same as the ``vdm-mitsuba`` command."""
import sys

from . import main

sys.exit(main())
