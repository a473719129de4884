"""Deprecated alias of :mod:`smahc.reproduce.paper` (moved in issue 35), for one release."""

import smahc.reproduce.paper as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.paper", _new, globals())
