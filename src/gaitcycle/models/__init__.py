"""Built-in walker models and the model registry.

``gaitcycle.models.simplest``, ``rimless``, ``compass``, ``torso3``, ``powered``, ``kneed``
and ``slip`` are the built-in ``Model``\\ s (the last two with several domains), each built
(and JAX imported) the first time it is asked for; the modules that build them are private.
Their descriptions (``describe_models``, ``Model.info``) are known without building them.

Models come from three places: the built-in ones, ``register(model)`` in the running
process, and installed packages that declare an entry point in the group
``gaitcycle.models`` (``ENTRY_POINT_GROUP``), e.g. in their ``pyproject.toml``::

    [project.entry-points."gaitcycle.models"]
    my_walker = "my_package.walker:model"

The entry point names a ``Model`` (or a function of no arguments returning one). Entry
points are loaded once, on the first ``get_model``, ``list_models`` or
``describe_models``; loading one runs its package's module, which builds its model and so
imports JAX. One that fails to load is reported by ``get_model`` under its entry-point
name and skipped, with a warning, by ``list_models`` and ``describe_models``.
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

from ._catalogue import BUILTIN
from .info import GaitEntry, GaitInfo, ModelInfo, Param, Parts

if TYPE_CHECKING:
    from importlib.metadata import EntryPoints

    from .base import Model, Params, SectionCheck

    compass: Model
    kneed: Model
    powered: Model
    rimless: Model
    simplest: Model
    slip: Model
    torso3: Model

ENTRY_POINT_GROUP = "gaitcycle.models"

_REGISTRY: dict[str, "Model"] = {}
_BUILT: dict[str, "Model"] = {}  # built-in name -> its Model, once built
_BROKEN: dict[str, str] = {}  # entry-point name -> why it did not load
_PLUGINS_LOADED: list[bool] = []
_FROM_BASE = ("Model", "Params", "SectionCheck")


def _builtin(name: str) -> "Model":
    """The built-in model ``name``, built on the first call from its description in ``_catalogue``."""
    if name not in _BUILT:
        info, module = BUILTIN[name]
        model = importlib.import_module(module).model
        if model.info != info:  # the module builds from the description; a mismatch is a bug here
            built = model.info
            differ = [f for f in ("name", "title", "citation", "state_names", "params", "gaits", "fall_text", "domains")
                      if getattr(built, f) != getattr(info, f)]
            raise RuntimeError(f"built-in model {name!r} does not match its description in models/_catalogue.py "
                               f"(they differ in: {', '.join(differ)})")
        _BUILT[name] = model
        _REGISTRY.setdefault(name, model)
    return _BUILT[name]


def __getattr__(name: str) -> Any:
    if name in BUILTIN:
        return _builtin(name)
    if name in _FROM_BASE:
        return getattr(importlib.import_module(".base", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def register(model: "Model") -> "Model":
    """Add a user model to the registry so the CLI and ``get_model`` can find it."""
    from .base import Model

    if not isinstance(model, Model):
        raise ValueError(f"register expects a Model, got {type(model).__name__}")
    _REGISTRY[model.name] = model
    return model


def is_registered(model: "Model") -> bool:
    """True when ``model`` is the registered model of its name (so its name alone finds it)."""
    name = getattr(model, "name", None)
    if not isinstance(name, str):
        return False
    if name in BUILTIN and name not in _REGISTRY:
        _builtin(name)
    return _REGISTRY.get(name) is model


def _entry_points() -> EntryPoints:
    from importlib.metadata import entry_points

    return entry_points(group=ENTRY_POINT_GROUP)


def _load_plugins() -> None:
    """Register the models of the installed entry points (group ``gaitcycle.models``), once."""
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED.append(True)
    try:
        eps = list(_entry_points())
    except Exception as e:  # a broken installation's metadata must not break the built-in models
        warnings.warn(f"gaitcycle: could not read the {ENTRY_POINT_GROUP!r} entry points: {e}", stacklevel=3)
        return
    if not eps:
        return
    from .base import Model

    for ep in eps:
        where = f"entry point {ep.name!r} ({ep.value}) of group {ENTRY_POINT_GROUP!r}"
        try:
            obj = ep.load()
            if callable(obj) and not isinstance(obj, Model):
                obj = obj()
        except Exception as e:
            _BROKEN[ep.name] = f"{where} failed to load: {type(e).__name__}: {e}"
            continue
        if not isinstance(obj, Model):
            _BROKEN[ep.name] = f"{where} gives a {type(obj).__name__}, not a gaitcycle Model"
            continue
        taken = _REGISTRY.get(obj.name) or (_builtin(obj.name) if obj.name in BUILTIN else None)
        if taken is not None and taken is not obj:
            _BROKEN[ep.name] = f"{where} gives a model named {obj.name!r}, a name already taken"
            continue
        register(obj)


def _names() -> list[str]:
    return sorted(set(_REGISTRY) | set(BUILTIN))


def get_model(name: str) -> "Model":
    """The registered model called ``name``; a ValueError lists the known names."""
    _load_plugins()
    if name in _REGISTRY:
        return _REGISTRY[name]
    if name in BUILTIN:
        return _builtin(name)
    if name in _BROKEN:
        raise ValueError(_BROKEN[name])
    raise ValueError(f"unknown model {name!r}; known models: {', '.join(_names())} (see `gaitcycle models`)")


def as_model(model: "Model | str", *, what: str = "model") -> "Model":
    """``model`` itself when it is a ``Model``, the registered model when it is a name.

    Every public entry point that takes a model takes either (``find_gait("simplest")``).
    Anything else is a ``UsageError`` naming the argument and what it received."""
    from ..errors import UsageError
    from .base import Model

    if isinstance(model, Model):
        return model
    if isinstance(model, str):
        try:
            return get_model(model)
        except ValueError as e:
            raise UsageError(str(e), "see `gaitcycle models` or gaitcycle.models.list_models()") from None
    raise UsageError(f"{what} must be a Model or a registered model's name, got {type(model).__name__}",
                     "e.g. gc.models.simplest or \"simplest\"")


def _warn_broken() -> None:
    for why in _BROKEN.values():
        warnings.warn(f"gaitcycle: {why}; skipped", stacklevel=3)


def list_models() -> list["Model"]:
    """The registered models by name (built-in, registered and installed by entry points); builds them all."""
    _load_plugins()
    _warn_broken()
    return [get_model(k) for k in _names()]


def describe_models() -> list[ModelInfo]:
    """The registered models' descriptions by name (``Model.info``), without building the built-in ones.

    This is what ``gaitcycle models`` prints; it imports no JAX unless an installed
    entry-point package or a registered model did already.
    """
    _load_plugins()
    _warn_broken()
    return [_REGISTRY[k].info if k in _REGISTRY else BUILTIN[k][0] for k in _names()]


__all__ = ["ENTRY_POINT_GROUP", "as_model", "GaitEntry", "GaitInfo", "Model", "ModelInfo", "Param", "Params", "Parts",
           "SectionCheck", "compass", "describe_models", "get_model", "is_registered", "list_models", "register",
           "kneed", "powered", "rimless", "simplest", "slip", "torso3"]
