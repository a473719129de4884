"""Deprecated alias of :mod:`smahc.cli` (moved in issue 35), for one release."""

import sys

import smahc.cli as _new
from smahc_env._moved import reexport

reexport("smahc_env.cli", _new, globals())

if __name__ == "__main__":  # pragma: no cover - python -m smahc_env.cli
    sys.exit(_new.main())
