"""`python -m qantara.cli ...` (and `torchrun -m qantara.cli ...`): the `qantara` command."""

import sys

from . import main

sys.exit(main())
