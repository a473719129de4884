"""Deprecated alias of :mod:`smahc.stability_plot` (moved in issue 35), for one release."""

import smahc.stability_plot as _new
from smahc_env._moved import reexport

reexport("smahc_env.stability_plot", _new, globals())
