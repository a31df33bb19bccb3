"""``python -m wamrt`` is the ``wamrt`` command."""

import sys

from wamrt.cli import main

sys.exit(main())
