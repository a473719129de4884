"""Deprecated alias of :mod:`smahc.reproduce.trends` (moved in issue 35), for one release."""

import smahc.reproduce.trends as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.trends", _new, globals())
