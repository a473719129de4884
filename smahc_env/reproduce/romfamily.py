"""Deprecated alias of :mod:`smahc.reproduce.romfamily` (moved in issue 35), for one release."""

import smahc.reproduce.romfamily as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.romfamily", _new, globals())
