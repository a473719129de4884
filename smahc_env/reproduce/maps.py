"""Deprecated alias of :mod:`smahc.reproduce.maps` (moved in issue 35), for one release."""

import smahc.reproduce.maps as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.maps", _new, globals())
