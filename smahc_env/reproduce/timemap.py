"""Deprecated alias of :mod:`smahc.reproduce.timemap` (moved in issue 35), for one release."""

import smahc.reproduce.timemap as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.timemap", _new, globals())
