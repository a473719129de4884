"""Deprecated alias of :mod:`smahc.reproduce.targets` (moved in issue 35), for one release."""

import smahc.reproduce.targets as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.targets", _new, globals())
