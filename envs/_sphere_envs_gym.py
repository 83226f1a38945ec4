# SPDX-License-Identifier: Apache-2.0
"""Startup hook: registers the SPHere tasks with Gymnasium when ``gymnasium`` is imported.

Installed as a top-level module next to ``sphere_envs_gym.pth`` (one line: ``import _sphere_envs_gym``), so it
runs at every interpreter start and must cost nothing: it imports nothing (``sys`` and ``os`` are loaded by
then) and only puts a finder at the front of ``sys.meta_path``. The finder answers no import itself; when
``gymnasium`` is imported it hands back gymnasium's own spec with a loader that, once gymnasium has run, loads
``sphere_envs/_registry.py`` on its own (not the ``sphere_envs`` package: that imports warp and newton,
seconds) and calls its ``register_envs()`` (string entry points, so nothing heavy is imported until
``gymnasium.make``), then takes the finder off ``sys.meta_path`` and restores gymnasium's loader.
``import sphere_envs`` later reuses the loaded ``sphere_envs._registry``, so both register through the same
function (idempotent). Where ``gymnasium`` is already imported when this module runs, it registers at once.

pyproject.toml force-includes this file and the ``.pth`` file in both wheels, the editable one too (as
copies): after editing this file, reinstall.
"""

import os
import sys

_TARGET = "gymnasium"
_PACKAGE = "sphere_envs"
_REGISTRY = "sphere_envs._registry"


def register():
    """Register the tasks via ``sphere_envs._registry`` without importing the ``sphere_envs`` package."""
    try:
        registry = sys.modules.get(_REGISTRY)
        if registry is None:
            import importlib.util

            package = importlib.util.find_spec(_PACKAGE)  # a top-level name: finds it, imports nothing
            if package is None or not package.submodule_search_locations:
                return  # not installed any more: nothing to register
            path = os.path.join(package.submodule_search_locations[0], "_registry.py")
            spec = importlib.util.spec_from_file_location(_REGISTRY, path)
            registry = importlib.util.module_from_spec(spec)
            sys.modules[_REGISTRY] = registry  # `import sphere_envs` picks this module up
            try:
                spec.loader.exec_module(registry)
            except BaseException:
                del sys.modules[_REGISTRY]
                raise
        registry.register_envs()
    except Exception as exc:  # never break `import gymnasium`
        import warnings

        warnings.warn(f"{__name__}: the SPHere environments were not registered ({exc!r}); "
                      "`import sphere_envs` registers them", RuntimeWarning, stacklevel=2)


class _Loader:
    """Gymnasium's own loader, then :func:`register`; put back in place of itself once gymnasium has run."""

    def __init__(self, loader):
        self.loader = loader

    def __getattr__(self, name):  # get_resource_reader, get_source, ...
        if name == "loader":
            raise AttributeError(name)
        return getattr(self.loader, name)

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        self.loader.exec_module(module)
        if getattr(module, "__loader__", None) is self:
            module.__loader__ = self.loader
        if getattr(module.__spec__, "loader", None) is self:
            module.__spec__.loader = self.loader
        uninstall()
        register()


class _Finder:
    """On ``sys.meta_path`` until gymnasium is imported; see the module docstring."""

    _busy = False

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname != _TARGET or cls._busy:
            return None
        cls._busy = True
        try:
            import importlib.util

            spec = importlib.util.find_spec(fullname)  # the other finders' answer
        finally:
            cls._busy = False
        if spec is not None and spec.loader is not None and hasattr(spec.loader, "exec_module"):
            spec.loader = _Loader(spec.loader)
        return spec

    @classmethod
    def invalidate_caches(cls):
        pass


def install():
    """Register now if gymnasium is already imported, else when it is (idempotent)."""
    if _TARGET in sys.modules:
        register()
    elif _Finder not in sys.meta_path:
        sys.meta_path.insert(0, _Finder)


def uninstall():
    while _Finder in sys.meta_path:
        sys.meta_path.remove(_Finder)


install()
