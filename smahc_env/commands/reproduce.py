"""Deprecated alias of :mod:`smahc.commands.reproduce` (moved in issue 35), for one release."""

import smahc.commands.reproduce as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.reproduce", _new, globals())
