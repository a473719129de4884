"""Deprecated alias of :mod:`smahc.commands.info` (moved in issue 35), for one release."""

import smahc.commands.info as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.info", _new, globals())
