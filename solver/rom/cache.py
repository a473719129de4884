"""On-disk cache of reduced-order models (validated ``.npz`` files).

A :class:`~solver.rom.model.ReducedModel` costs seconds to build; the cache keeps it
under ``$SMAHC_CACHE_DIR`` (or ``~/.cache/smahc/rom``) as ``rom-<key>.npz``, where
``key`` is the sha256 of

* the configuration hash (:func:`solver.config.config_hash`: physics and mesh),
* ``n_modes``, the temperature grid (exact float bits), the basis options
  (``basis_dT``, static shapes: their ``(dT, lambda)`` or the sha256 of the vector),
* :data:`FORMAT_VERSION`, the reduction's ``ALGORITHM_VERSION`` and ``solver.__version__``.

The key names the physics (a trained agent records it); the file also records
:func:`fe_code_fingerprint`, the sha256 of the FE model's source files and material data,
and :func:`load_or_build` rejects (and rebuilds) a file written by other FE code: a cache
never outlives the code that produced it (an installed release never changes its code,
so its caches persist).

A certified ROM's certificate (:mod:`solver.rom.certificate`: FE and ROM flutter boundaries
per certified temperature) is part of the metadata and read back with the ROM; the
certification options (temperatures, tolerance, largest basis) are part of the key.
Format 3 (issue 21) added it; files of format 2 are rebuilt.

``K2`` and ``K3`` are fully symmetric, so a file stores only their entries at sorted
index tuples (``i <= j <= k (<= l)``: ``C(N + 3, 4)`` of the ``N^4`` entries of ``K3``,
18x smaller at N = 20) and the loader expands them; a tensor that is not bitwise
symmetric is stored in full.

Files are written atomically (:func:`solver.io.write_atomic`: temporary file, fsync,
:func:`os.replace`), so an interrupted writer never leaves a partial file. On load every
file is validated (format version, key, array names, dtypes and shapes, finite values,
and a sha256 checksum over all arrays and metadata); a stale or corrupt file is never
trusted: :func:`load_or_build` warns (:class:`RomCacheWarning`), rebuilds and overwrites
it.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np

from solver.io import write_atomic
from solver.rom.model import (
    ALGORITHM_VERSION,
    ARRAY_FIELDS,
    FLOAT_FIELDS,
    INT_FIELDS,
    STR_FIELDS,
    ReducedModel,
)

__all__ = [
    "FORMAT_VERSION",
    "RomCacheError",
    "RomCacheWarning",
    "cache_dir",
    "cache_key",
    "cache_path",
    "load_or_build",
    "load_rom",
    "save_rom",
]

#: Version of the file layout (part of the key and stored in every file).
FORMAT_VERSION = 3

_log = logging.getLogger(__name__)


class RomCacheError(ValueError):
    """A cache file is unreadable, stale or corrupt (the message says which check failed)."""


class RomCacheWarning(UserWarning):
    """A cache file was rejected and the ROM rebuilt."""


def cache_dir(directory: str | os.PathLike | None = None) -> Path:
    """The cache directory: ``directory``, else ``$SMAHC_CACHE_DIR``, else the default.

    The default is ``~/.cache/smahc/rom``.
    """
    if directory is not None:
        return Path(directory)
    env = os.environ.get("SMAHC_CACHE_DIR")
    if env:
        return Path(env)
    return Path.home() / ".cache" / "smahc" / "rom"


#: files (relative to the ``solver`` package) whose content determines FE results: the
#: element, assembly, model, laminate and materials, static, buckling and flutter solvers,
#: the reduction (its builder, basis, coefficients, certificate, and the ROM type with its
#: temperature interpolation), and the material tables (not the ROM time integration or
#: reporting)
FE_SOURCE_PATTERNS = ("*.py", "data/*.csv", "flutter/*.py", "rom/reduce.py", "rom/model.py",
                      "rom/basis.py", "rom/coefficients.py", "rom/certificate.py")
_FE_SOURCE_EXCLUDE = ("reproduce.py",)


@functools.lru_cache(maxsize=4)
def fe_code_fingerprint(root: str | None = None) -> str:
    """sha256 (hex) over the names and bytes of the FE source files and material data.

    Files matched by :data:`FE_SOURCE_PATTERNS` under the ``solver`` package (sorted by
    path), except ``reproduce.py``. Part of every ROM and flutter-table cache key, so that
    a cache never outlives the code that produced it.

    Parameters
    ----------
    root : str, optional
        Package directory (default: this ``solver`` package; tests pass a copy).
    """
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    files = sorted({p for pat in FE_SOURCE_PATTERNS for p in root.glob(pat)
                    if p.is_file() and p.name not in _FE_SOURCE_EXCLUDE})
    h = hashlib.sha256()
    for p in files:
        h.update(p.relative_to(root).as_posix().encode("utf-8"))
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def cache_key(config_hash: str, n_modes: int, dT_grid, basis_options: dict) -> str:
    """sha256 (hex) of everything a ROM depends on (see module docstring).

    Parameters
    ----------
    config_hash : str
        :func:`solver.config.config_hash` of the panel configuration.
    n_modes : int
    dT_grid : array_like (nT,)
        Temperature rises (deg C); keyed by their exact float64 bits.
    basis_options : dict
        JSON-able basis options (``basis_dT``, static-shape descriptors).
    """
    import solver

    grid = np.ascontiguousarray(np.asarray(dT_grid, dtype="<f8"))
    payload = {
        "format_version": FORMAT_VERSION,
        "algorithm_version": ALGORITHM_VERSION,
        "solver_version": str(getattr(solver, "__version__", "")),
        "config_hash": str(config_hash),
        "n_modes": int(n_modes),
        "dT_grid_sha256": hashlib.sha256(grid.tobytes()).hexdigest(),
        "dT_grid_size": int(grid.size),
        "basis": basis_options,
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def cache_path(key: str, directory: str | os.PathLike | None = None) -> Path:
    """Path of the cache file of ``key``."""
    return cache_dir(directory) / f"rom-{key}.npz"


def _meta(rom) -> dict:
    meta = {name: getattr(rom, name) for name in FLOAT_FIELDS + STR_FIELDS + INT_FIELDS}
    meta["basis_info"] = rom.basis_info
    meta["certificate"] = rom.certificate
    meta["format_version"] = FORMAT_VERSION
    meta["fe_code"] = fe_code_fingerprint()
    return meta


def _checksum(arrays: dict, meta_text: str) -> str:
    h = hashlib.sha256()
    h.update(meta_text.encode("utf-8"))
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode("utf-8"))
        h.update(f"{a.dtype.str}{a.shape}".encode("ascii"))
        h.update(a.tobytes())
    return h.hexdigest()


_PACK_CACHE: dict = {}


def _pack_maps(N: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices of the sorted tuples of an ``N^order`` tensor, and each entry's tuple.

    Returns ``(sel, pos)``: ``packed = full.reshape(nT, -1)[:, sel]`` and
    ``full = packed[:, pos]`` (entry -> its sorted tuple's position in ``sel``).
    """
    key = (N, order)
    maps = _PACK_CACHE.get(key)
    if maps is None:
        idx = np.indices((N,) * order).reshape(order, -1)
        lin_sorted = np.ravel_multi_index(tuple(np.sort(idx, axis=0)), (N,) * order)
        sel = np.unique(lin_sorted)  # sorted tuples, in flat (lexicographic) order
        pos = np.searchsorted(sel, lin_sorted)
        maps = _PACK_CACHE[key] = (sel, pos)
    return maps


_PACKED = {"K2": 3, "K3": 4}


def _pack(arrays: dict) -> dict:
    """Replace fully symmetric K2, K3 by their sorted-tuple entries (``<name>_packed``)."""
    out = dict(arrays)
    for name, order in _PACKED.items():
        K = arrays[name]
        nT, N = K.shape[0], K.shape[1]
        sel, pos = _pack_maps(N, order)
        packed = np.ascontiguousarray(K.reshape(nT, -1)[:, sel])
        if np.array_equal(packed[:, pos], K.reshape(nT, -1)):
            del out[name]
            out[f"{name}_packed"] = packed
            out[f"{name}_shape"] = np.array(K.shape, dtype="<i8")
    return out


def _unpack(arrays: dict, path) -> dict:
    out = dict(arrays)
    for name, order in _PACKED.items():
        if f"{name}_packed" not in arrays:
            continue
        shape = tuple(int(x) for x in out.pop(f"{name}_shape"))
        packed = out.pop(f"{name}_packed")
        if len(shape) != order + 1 or len(set(shape[1:])) != 1:
            raise RomCacheError(f"{path}: {name} has an invalid shape record {shape}")
        sel, pos = _pack_maps(shape[1], order)
        if packed.shape != (shape[0], sel.size):
            raise RomCacheError(f"{path}: packed {name} has shape {packed.shape}, expected "
                                f"{(shape[0], sel.size)}")
        out[name] = packed[:, pos].reshape(shape)
    return out


def _serialize(rom) -> bytes:
    arrays = _pack({name: np.ascontiguousarray(getattr(rom, name), dtype="<f8")
                    for name in ARRAY_FIELDS})
    meta_text = json.dumps(_meta(rom), sort_keys=True, allow_nan=False)
    buf = io.BytesIO()
    np.savez(buf, __meta__=np.array(meta_text), __checksum__=np.array(_checksum(arrays, meta_text)),
             **arrays)
    return buf.getvalue()


def save_rom(rom, path: str | os.PathLike) -> Path:
    """Write ``rom`` to ``path`` atomically (the directory is created if missing)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, _serialize(rom))


def load_rom(path: str | os.PathLike, expected_key: str | None = None, *,
             fe_code: str | None = None):
    """Read and validate a cached ROM.

    Parameters
    ----------
    path : str or PathLike
    expected_key : str, optional
        The key the file must carry.
    fe_code : str, optional
        The :func:`fe_code_fingerprint` the file must carry (the cache passes the current
        one; a ROM saved explicitly loads under any code).

    Returns
    -------
    ReducedModel

    Raises
    ------
    RomCacheError
        Unreadable file, wrong format version or key, missing or misshapen arrays,
        non-finite values, checksum mismatch.
    FileNotFoundError
        No file at ``path``.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            wanted = set(ARRAY_FIELDS)
            for name in _PACKED:
                if f"{name}_packed" in names:
                    wanted = (wanted - {name}) | {f"{name}_packed", f"{name}_shape"}
            missing = ({"__meta__", "__checksum__"} | wanted) - names
            if missing:
                raise RomCacheError(f"{path}: missing entries {sorted(missing)}")
            meta_text = str(z["__meta__"][()])
            stored_sum = str(z["__checksum__"][()])
            stored = {name: np.array(z[name]) for name in sorted(wanted)}
    except FileNotFoundError:
        raise
    except RomCacheError:
        raise
    except Exception as exc:  # any parse failure of an untrusted file
        # besides OSError / ValueError / BadZipFile, damaged bytes make zipfile and numpy
        # raise tokenize.TokenError, SyntaxError (.npy header), NotImplementedError (zip
        # flags), RuntimeError ("encrypted"), zlib.error, OverflowError, MemoryError
        # (shape): all mean an unreadable file, to rebuild
        raise RomCacheError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from None
    try:
        meta = json.loads(meta_text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise RomCacheError(f"{path}: metadata is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise RomCacheError(f"{path}: metadata is not a JSON object")
    if meta.get("format_version") != FORMAT_VERSION:
        raise RomCacheError(f"{path}: format version {meta.get('format_version')!r}, "
                            f"expected {FORMAT_VERSION} (stale)")
    if expected_key is not None and meta.get("key") != expected_key:
        raise RomCacheError(f"{path}: key {meta.get('key')!r} does not match {expected_key!r}")
    if fe_code is not None and meta.get("fe_code") != fe_code:
        raise RomCacheError(f"{path}: built by other FE code (fingerprint "
                            f"{str(meta.get('fe_code'))[:12]}..., now {fe_code[:12]}...; stale)")
    for name, a in stored.items():
        if name.endswith("_shape"):
            continue
        if a.dtype != np.float64:
            raise RomCacheError(f"{path}: array {name!r} has dtype {a.dtype}, expected float64")
        if not np.all(np.isfinite(a)):
            raise RomCacheError(f"{path}: array {name!r} has non-finite values")
    if _checksum(stored, meta_text) != stored_sum:
        raise RomCacheError(f"{path}: checksum mismatch (corrupt file)")
    arrays = _unpack(stored, path)
    try:
        kwargs = {name: meta[name] for name in FLOAT_FIELDS + STR_FIELDS + INT_FIELDS}
        return ReducedModel(**kwargs, **arrays, basis_info=meta["basis_info"],
                            certificate=meta.get("certificate", {}))
    except (KeyError, TypeError, ValueError) as exc:
        raise RomCacheError(f"{path}: inconsistent content ({exc})") from None


def load_or_build(key: str, build, directory: str | os.PathLike | None = None):
    """The cached ROM of ``key`` if its file is valid, else ``build()`` (saved atomically).

    A rejected file (stale, corrupt) is reported with a :class:`RomCacheWarning` and
    through the ``solver.rom.cache`` logger, then rebuilt and overwritten. A cache
    directory that cannot be written only warns (the built ROM is returned).

    Parameters
    ----------
    key : str
    build : callable
        ``build() -> ReducedModel`` (its ``key`` must equal ``key``).
    directory : str or PathLike, optional
        See :func:`cache_dir`.
    """
    path = cache_path(key, directory)
    if path.exists():
        try:
            rom = load_rom(path, key, fe_code=fe_code_fingerprint())
            _log.debug("ROM cache hit %s", path)
            return rom
        except RomCacheError as exc:
            msg = f"ROM cache: rejected {exc}; rebuilding"
            _log.warning(msg)
            warnings.warn(msg, RomCacheWarning, stacklevel=3)
    rom = build()
    if rom.key != key:
        raise ValueError(f"ROM cache: the built ROM's key {rom.key!r} differs from {key!r}")
    try:
        save_rom(rom, path)
        _log.info("ROM cache: wrote %s", path)
    except OSError as exc:
        msg = f"ROM cache: could not write {path} ({exc}); continuing without the cache"
        _log.warning(msg)
        warnings.warn(msg, RomCacheWarning, stacklevel=3)
    return rom
