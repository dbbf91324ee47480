"""``python -m daejnea.cli``."""

import sys

from daejnea.cli.app import main

sys.exit(main())
