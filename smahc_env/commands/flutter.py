"""Deprecated alias of :mod:`smahc.commands.flutter` (moved in issue 35), for one release."""

import smahc.commands.flutter as _new
from smahc_env._moved import reexport

reexport("smahc_env.commands.flutter", _new, globals())
