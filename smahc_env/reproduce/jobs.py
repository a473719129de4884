"""Deprecated alias of :mod:`smahc.reproduce.jobs` (moved in issue 35), for one release."""

import smahc.reproduce.jobs as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.jobs", _new, globals())
