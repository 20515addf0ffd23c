"""``python -m nftsmc_pin.cli``: the ``nftsmc-pin`` command."""

import sys

from .app import main

sys.exit(main())
