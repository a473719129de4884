"""Deprecated alias of :mod:`smahc.reproduce.report` (moved in issue 35), for one release."""

import smahc.reproduce.report as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.report", _new, globals())
