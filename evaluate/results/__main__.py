"""``python -m evaluate.results``."""

import sys

from evaluate.results.orchestration import main

sys.exit(main())
