"""``python -m ftfc.cli``: the ``ftfc`` command."""

import sys

from ftfc.cli.main import main

sys.exit(main())
