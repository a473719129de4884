"""Deprecated alias of :mod:`smahc.reproduce.rows` (moved in issue 35), for one release."""

import smahc.reproduce.rows as _new
from smahc_env._moved import reexport

reexport("smahc_env.reproduce.rows", _new, globals())
