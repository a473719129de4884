"""Deprecated alias of :mod:`smahc.commands.full_order` (moved in issue 35), for one release."""

import smahc.commands.full_order as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.full_order", _new, globals())
