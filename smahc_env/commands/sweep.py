"""Deprecated alias of :mod:`smahc.commands.sweep` (moved in issue 35), for one release."""

import smahc.commands.sweep as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.sweep", _new, globals())
