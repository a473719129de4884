"""Deprecated alias of :mod:`smahc.commands.agents` (moved in issue 35), for one release."""

import smahc.commands.agents as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.agents", _new, globals())
