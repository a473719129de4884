"""Deprecated alias of :mod:`smahc.commands.time_map` (moved in issue 35), for one release."""

import smahc.commands.time_map as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.time_map", _new, globals())
