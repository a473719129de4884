"""Deprecated alias of :mod:`smahc.commands.sma` (moved in issue 35), for one release."""

import smahc.commands.sma as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.sma", _new, globals())
