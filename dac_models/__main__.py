"""``python -m dac_models`` is the ``dac`` command (``torchrun ... -m dac_models predict ...``)."""

import sys

from .cli import main

sys.exit(main())
