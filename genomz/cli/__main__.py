"""``python -m genomz.cli``: the ``genomz`` command."""

import sys

from genomz.cli import main

sys.exit(main())
