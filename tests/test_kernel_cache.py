"""Tests of ``solver.rom.kernel_cache.flush_if_stale`` (numba cache of kernels that call other
modules). Expected behaviour: the cache index of every kernel is flushed exactly when the
stamp is missing or a dependency's source changed, and never on an unwritable cache."""

from __future__ import annotations

from solver.rom.kernel_cache import declare_parts, flush_if_stale


class _FakeCache:
    def __init__(self, path):
        self.cache_path = str(path)
        self.flushes = 0

    def flush(self):
        self.flushes += 1


class _FakeKernel:
    def __init__(self, path):
        self._cache = _FakeCache(path)


def test_flushes_when_missing_or_changed_only(tmp_path):
    """First call (no stamp) and a call after a dependency changed flush every kernel; an
    unchanged dependency does not."""
    dep = tmp_path / "dep.py"
    dep.write_text("x = 1\n")
    cache_dir = tmp_path / "cache"
    kernels = [_FakeKernel(cache_dir), _FakeKernel(cache_dir)]
    assert flush_if_stale(kernels, [dep], "m.deps") is True
    assert [k._cache.flushes for k in kernels] == [1, 1]
    assert flush_if_stale(kernels, [dep], "m.deps") is False
    assert [k._cache.flushes for k in kernels] == [1, 1]
    dep.write_text("x = 2\n")
    assert flush_if_stale(kernels, [dep], "m.deps") is True
    assert [k._cache.flushes for k in kernels] == [2, 2]
    # another module's stamp is independent
    assert flush_if_stale(kernels, [dep], "other.deps") is True


def test_a_declared_part_of_a_dependency_counts_as_the_dependency(tmp_path):
    """A module split into parts (``declare_parts``): a kernel listing only the module's file
    is flushed when a part changes, and not when nothing changed."""
    dep, part = tmp_path / "dep.py", tmp_path / "part.py"
    dep.write_text("x = 1\n")
    part.write_text("y = 1\n")
    declare_parts(dep, [part])
    k = _FakeKernel(tmp_path / "cache")
    assert flush_if_stale([k], [dep], "m.deps") is True
    assert flush_if_stale([k], [dep], "m.deps") is False
    part.write_text("y = 2\n")
    assert flush_if_stale([k], [dep], "m.deps") is True
    assert k._cache.flushes == 2


def test_no_cache_or_unreadable_dependency_is_not_an_error(tmp_path):
    """A kernel without a cache, or a missing dependency file, returns False and flushes
    nothing (numba then compiles in memory)."""

    class NoCache:
        _cache = None

    assert flush_if_stale([NoCache()], [tmp_path / "dep.py"], "m.deps") is False
    k = _FakeKernel(tmp_path / "cache")
    assert flush_if_stale([k], [tmp_path / "missing.py"], "m.deps") is False
    assert k._cache.flushes == 0


def test_real_kernels_are_stamped():
    """The Newmark engine and the vector env stamp their caches on import (a writable
    cache directory, as in CI)."""
    from pathlib import Path

    from smahc_env import kernel as env_kernel
    from solver.rom import newmark

    for kernel, name in [(newmark.panels_run, "solver_rom_newmark.deps"),
                         (env_kernel._step, "smahc_env_kernel.deps")]:
        path = getattr(getattr(kernel, "_cache", None), "cache_path", None)
        assert path is not None
        assert (Path(path) / name).exists()
