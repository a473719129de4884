"""Deprecated alias of :mod:`smahc.processes` (moved in issue 35), for one release."""

import smahc.processes as _new
from smahc_env._moved import reexport

reexport("smahc_env.processes", _new, globals())
