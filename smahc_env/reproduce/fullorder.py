"""Deprecated alias of :mod:`smahc.reproduce.fullorder` (moved in issue 35), for one release."""

import smahc.reproduce.fullorder as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.fullorder", _new, globals())
