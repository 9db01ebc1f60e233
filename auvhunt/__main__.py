"""``python -m auvhunt``: the command line (``auvhunt.cli``)."""

import sys

from auvhunt.cli import main

sys.exit(main())
