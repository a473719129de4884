"""Deprecated alias of :mod:`smahc.reproduce` (moved in issue 35), for one release."""

from smahc_env._moved import package_getattr


def __getattr__(name):
    import smahc.reproduce as new

    return package_getattr("smahc_env.reproduce", new, globals(), name)
