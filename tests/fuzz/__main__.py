"""`python -m tests.fuzz --count 100000`: the long fuzz campaign (see `harness`)."""

import sys

from tests.fuzz.harness import main

sys.exit(main())
