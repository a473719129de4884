"""Deprecated alias of :mod:`smahc.commands.rom` (moved in issue 35), for one release."""

import smahc.commands.rom as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.rom", _new, globals())
