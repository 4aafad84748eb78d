"""``python -m wrbus_opt.cli``: the ``wrbus`` command."""

import sys

from wrbus_opt.cli import main

sys.exit(main())
