"""Deprecated alias of :mod:`smahc.reproduce.classical` (moved in issue 35), for one release."""

import smahc.reproduce.classical as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.classical", _new, globals())
