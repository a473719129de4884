"""``python -m smahc``: the ``smahc`` command (:func:`smahc.cli.main`)."""

import sys

from smahc.cli import main

if __name__ == "__main__":  # pragma: no cover - run as a program
    sys.exit(main())
