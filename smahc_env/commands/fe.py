"""Deprecated alias of :mod:`smahc.commands.fe` (moved in issue 35), for one release."""

import smahc.commands.fe as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.fe", _new, globals())
