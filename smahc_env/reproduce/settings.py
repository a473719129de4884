"""Deprecated alias of :mod:`smahc.reproduce.settings` (moved in issue 35), for one release."""

import smahc.reproduce.settings as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.settings", _new, globals())
