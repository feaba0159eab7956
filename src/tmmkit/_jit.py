"""numba compilation for tmmkit's kernels.

``jit`` is ``numba.njit`` with an on-disk cache: a kernel is compiled on its first call (for
the argument types of that call, never at import) and stored, so that later processes load it
in milliseconds. The cache is, in order: ``NUMBA_CACHE_DIR`` when set (numba's own rule), else
the user cache directory, ``~/.cache/tmmkit/numba`` on Linux (``$XDG_CACHE_HOME`` respected;
the platform's cache folder elsewhere, as numba's own user-wide cache), else numba's defaults
(the package's ``__pycache__``, numba's user cache); where none is writable, every process
compiles what it uses.

Inside that folder the kernels live in a subfolder named by :func:`source_fingerprint`, a hash of
the source of every tmmkit module that defines kernels: numba's own index checks only the file of
the function it loads, so a kernel that calls a changed kernel of another module (the run loops
of :mod:`tmmkit.filters.compiled` call :mod:`tmmkit.filters.kernels`) would otherwise load stale
machine code after an upgrade or an edit. A change of any kernel module compiles anew.

A process that compiles a kernel (a cold cache) can say so once, on stderr, before the first
compilation: the command line tool turns this on (:func:`announce_compilation`); a warm cache
prints nothing. This module imports numba only when the first kernel is defined, so that
importing it (the command line's entry point does) costs nothing.
"""

from __future__ import annotations

import os
import sys

_ANNOUNCE = {"on": False, "done": False}

COMPILE_NOTE = (
    "note: compiling tmmkit's numba kernels for first use (about {seconds} s, once; "
    "cached in {where}) ..."
)
"""The line printed before the first compilation in a process (see :func:`announce_compilation`)."""

_FIRST_USE_SECONDS = "10-30"
"""What a command's first compilation costs on a 2-core machine (docs/filters.md)."""


def announce_compilation(on: bool = True) -> None:
    """Print :data:`COMPILE_NOTE` on stderr before the first kernel compilation of this process
    (nothing when every kernel comes from the cache)."""
    _ANNOUNCE["on"] = on


def cache_dir() -> str:
    """The directory of tmmkit's compiled kernels (see the module docstring)."""
    explicit = os.environ.get("NUMBA_CACHE_DIR")
    if explicit:
        return explicit
    if os.name == "posix" and sys.platform != "darwin":
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return os.path.join(base, "tmmkit", "numba")
    from numba.misc.appdirs import AppDirs

    return os.path.join(AppDirs(appname="tmmkit", appauthor=False).user_cache_dir, "numba")


KERNEL_IMPORT = b"from tmmkit._jit import jit"
"""The line that marks a kernel module (one whose source goes into :func:`source_fingerprint`)."""


def kernel_modules() -> list[str]:
    """Paths, relative to the package folder (``/``-separated), of tmmkit's kernel modules:
    the package's ``.py`` files containing :data:`KERNEL_IMPORT`, sorted."""
    root = os.path.dirname(os.path.abspath(__file__))
    found = []
    for folder, _, files in os.walk(root):
        for name in files:
            path = os.path.join(folder, name)
            if name.endswith(".py"):
                with open(path, "rb") as f:
                    if KERNEL_IMPORT in f.read():
                        found.append(os.path.relpath(path, root).replace(os.sep, "/"))
    return sorted(found)


def source_fingerprint() -> str:
    """12 hex digits of SHA-1 over the relative paths and contents of :func:`kernel_modules`,
    computed once a process (~5 ms)."""
    if "fingerprint" not in _STATE:
        import hashlib

        root = os.path.dirname(os.path.abspath(__file__))
        h = hashlib.sha1()
        for rel in kernel_modules():
            with open(os.path.join(root, rel), "rb") as f:
                h.update(rel.encode() + b"\0" + f.read() + b"\0")
        _STATE["fingerprint"] = h.hexdigest()[:12]
    return _STATE["fingerprint"]


def _make_cache_class():
    """numba's FunctionCache with the tmmkit user cache tried before numba's default places."""
    from numba.core import caching

    class UserCacheLocator(caching.UserProvidedCacheLocator):
        """``cache_dir()/<source fingerprint>/<source folder>_<hash>`` (``cache_dir()`` is
        NUMBA_CACHE_DIR when set): numba's NUMBA_CACHE_DIR layout, one level down."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(cache_dir(), source_fingerprint(),
                                            self.get_suitable_cache_subpath(py_file))

        @classmethod
        def from_function(cls, py_func, py_file):
            return super(caching.UserProvidedCacheLocator, cls).from_function(py_func, py_file)

    class Impl(caching.CompileResultCacheImpl):
        @property
        def _locator_classes(self):
            """The fingerprinted folder first, then numba's own locators (read when a kernel is
            defined: where the folder is not writable); none if numba has none."""
            numba_own = list(caching.CompileResultCacheImpl._locator_classes)
            if not numba_own:
                return []
            return [UserCacheLocator, *numba_own]

    class FunctionCache(caching.FunctionCache):
        _impl_class = Impl

    return FunctionCache


def _on_compile_start(event) -> None:
    """numba:compile listener: the one-line note before the first compilation (a cache miss)."""
    if not _ANNOUNCE["on"] or _ANNOUNCE["done"]:
        return
    _ANNOUNCE["done"] = True
    where = cache_dir()
    home = os.path.expanduser("~")
    if where.startswith(home + os.sep):
        where = "~" + where[len(home) :]
    print(COMPILE_NOTE.format(seconds=_FIRST_USE_SECONDS, where=where), file=sys.stderr, flush=True)


_STATE: dict = {}


def _setup():
    """Once per process: the cache class and the compile listener (None if numba lacks them)."""
    if "cache" not in _STATE:
        try:
            cache = _make_cache_class()
        except (ImportError, AttributeError):  # pragma: no cover - other numba versions
            cache = None
        try:
            from numba.core import event

            class Listener(event.Listener):
                def on_start(self, ev):
                    _on_compile_start(ev)

                def on_end(self, ev):
                    pass

            event.register("numba:compile", Listener())
        except (ImportError, AttributeError):  # pragma: no cover - other numba versions
            pass
        _STATE["cache"] = cache
    return _STATE["cache"]


def jit(fn=None, **options):
    """Decorator: a numba nopython function compiled on first call and cached on disk when
    possible (``options`` as numba.njit's, e.g. ``inline="always"``)."""
    from numba import njit

    cache = _setup()

    def compile_(f):
        if cache is not None:
            dispatcher = njit(**options)(f)
            try:
                dispatcher._cache = cache(f)  # what numba's cache=True does, with our locators
                return dispatcher
            except RuntimeError:  # "cannot cache function ...: no locator available"
                return dispatcher
        try:
            return njit(cache=True, **options)(f)
        except RuntimeError:
            return njit(**options)(f)

    return compile_(fn) if fn is not None else compile_


def specialised(body, name: str, doc: str, **constants):
    """A compiled copy of the function ``body`` named ``name`` whose globals ``constants``
    (names that ``body`` reads, e.g. a kernel to call or a bool switch) are bound to the given
    values: numba freezes globals as compile-time constants and prunes the branches they
    decide before typing, so each copy compiles only its own code (one body for several
    filters or models, without the cost of inlining a body behind a wrapper: numba issue
    #8989). numba caches each copy like a module-level function, under ``name``."""
    import types

    g = dict(body.__globals__)
    g.update(constants)
    f = types.FunctionType(body.__code__, g, name, body.__defaults__)
    f.__qualname__ = name
    f.__module__ = body.__module__
    f.__doc__ = doc
    return jit(f)
