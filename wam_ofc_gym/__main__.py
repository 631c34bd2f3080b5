"""``python -m wam_ofc_gym``: the ``wam-ofc`` command (:mod:`wam_ofc_gym.cli`)."""

import sys

from .cli import main

sys.exit(main())
