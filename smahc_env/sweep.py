"""Deprecated alias of :mod:`smahc.sweep` (moved in issue 35), for one release."""

import smahc.sweep as _new
from smahc_env._moved import reexport

reexport("smahc_env.sweep", _new, globals())
