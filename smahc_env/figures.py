"""Deprecated alias of :mod:`smahc.figures` (moved in issue 35), for one release."""

import smahc.figures as _new
from smahc_env._moved import reexport

reexport("smahc_env.figures", _new, globals())
