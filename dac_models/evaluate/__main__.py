"""``python -m dac_models.evaluate`` runs :func:`dac_models.evaluate.cli.main`."""

import sys

from .cli import main

sys.exit(main())
