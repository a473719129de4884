"""Deprecated alias of :mod:`smahc.commands.compile` (moved in issue 35), for one release."""

import smahc.commands.compile as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.compile", _new, globals())
