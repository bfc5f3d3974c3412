"""``python -m dac_models.train`` runs :func:`dac_models.train.cli.main`."""

import sys

from .cli import main

sys.exit(main())
