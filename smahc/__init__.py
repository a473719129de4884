"""smahc: the ``smahc`` application, on top of the library, the environments and the agents.

The top layer of the project (``docs/architecture.md``): ``solver`` (the FE model and the
ROM) <- ``smahc_env`` (the Gymnasium environments) <- ``agents`` (controllers, training,
evaluation, benchmark) <- ``smahc``. It holds what only the command line and the paper's
reproduction use; nothing below it imports it (``tests/test_layers.py``). Importing this
package imports nothing (the commands load their modules when they run).

Modules
-------
``smahc.cli``             the ``smahc`` command (``main(argv) -> int``; ``python -m smahc``)
``smahc.commands``        its subcommands, one module per command group, and their helpers
``smahc.reproduce``       ``smahc reproduce``: the paper's Sec. IV, its stages, checks, report
``smahc.sweep``           ``smahc sweep``: parallel parameter sweeps (optional dask, xarray)
``smahc.figures``         the reproduction's figures; ``smahc.plots``, ``smahc.stability_plot``:
                          the commands' plots (matplotlib)
``smahc.processes``       worker processes that ignore the terminal's Ctrl-C (reproduce, sweep)
"""

__all__: list[str] = []
