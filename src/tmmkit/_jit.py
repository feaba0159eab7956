"""numba compilation for tmmkit's kernels.

``jit`` is ``numba.njit`` with an on-disk cache: a kernel is compiled on its first call (for
the argument types of that call, never at import) and stored, so that later processes load it
in milliseconds. The cache is, in order: ``NUMBA_CACHE_DIR`` when set (numba's own rule), else
the user cache directory, ``~/.cache/tmmkit/numba`` on Linux (``$XDG_CACHE_HOME`` respected;
the platform's cache folder elsewhere, as numba's own user-wide cache), else numba's defaults
(the package's ``__pycache__``, numba's user cache); where none is writable, every process
compiles what it uses.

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

_FIRST_USE_SECONDS = "20-40"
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


def _make_cache_class():
    """numba's FunctionCache with the tmmkit user cache tried before numba's default places."""
    from numba.core import caching, config

    class UserCacheLocator(caching.UserProvidedCacheLocator):
        """``cache_dir()/<source folder>_<hash>``: the layout of NUMBA_CACHE_DIR."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(cache_dir(), self.get_suitable_cache_subpath(py_file))

        @classmethod
        def from_function(cls, py_func, py_file):
            if config.CACHE_DIR:  # NUMBA_CACHE_DIR: numba's own locator
                return None
            return super(caching.UserProvidedCacheLocator, cls).from_function(py_func, py_file)

    class Impl(caching.CompileResultCacheImpl):
        @property
        def _locator_classes(self):
            """numba's locators (read when a kernel is defined) with the user folder second,
            after NUMBA_CACHE_DIR's; none if numba has none."""
            numba_own = list(caching.CompileResultCacheImpl._locator_classes)
            if not numba_own:
                return []
            first = caching.UserProvidedCacheLocator
            return [first, UserCacheLocator, *(c for c in numba_own if c is not first)]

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
