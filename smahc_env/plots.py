"""Deprecated alias of :mod:`smahc.plots` (moved in issue 35), for one release."""

import smahc.plots as _new
from smahc_env._moved import reexport

reexport("smahc_env.plots", _new, globals())
