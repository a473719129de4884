"""Deprecated alias of :mod:`smahc.commands` (moved in issue 35), for one release."""

from smahc_env._moved import package_getattr


def __getattr__(name):
    import smahc.commands as new

    return package_getattr("smahc_env.commands", new, globals(), name)
