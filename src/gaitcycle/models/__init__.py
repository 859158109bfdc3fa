"""Built-in walker models and the model registry.

Models come from three places: the built-in ones below, ``register(model)`` in the
running process, and installed packages that declare an entry point in the group
``gaitcycle.models`` (``ENTRY_POINT_GROUP``), e.g. in their ``pyproject.toml``::

    [project.entry-points."gaitcycle.models"]
    my_walker = "my_package.walker:model"

The entry point names a ``Model`` (or a function of no arguments returning one). Entry
points are loaded once, on the first ``get_model`` or ``list_models``; one that fails to
load is reported by ``get_model`` under its entry-point name and skipped, with a warning,
by ``list_models``.
"""

import warnings

from .base import GaitEntry, Model, Param, Params
from .compass import model as compass
from .rimless import model as rimless
from .simplest import model as simplest
from .torso3 import model as torso3

ENTRY_POINT_GROUP = "gaitcycle.models"

_REGISTRY: dict[str, Model] = {}
_BROKEN: dict[str, str] = {}  # entry-point name -> why it did not load
_PLUGINS_LOADED: list[bool] = []


def register(model: Model) -> Model:
    """Add a user model to the registry so the CLI and ``get_model`` can find it."""
    if not isinstance(model, Model):
        raise ValueError(f"register expects a Model, got {type(model).__name__}")
    _REGISTRY[model.name] = model
    return model


def is_registered(model: Model) -> bool:
    """True when ``model`` is the registered model of its name (so its name alone finds it)."""
    return _REGISTRY.get(getattr(model, "name", None)) is model


def _entry_points():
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
        if obj.name in _REGISTRY and _REGISTRY[obj.name] is not obj:
            _BROKEN[ep.name] = f"{where} gives a model named {obj.name!r}, a name already taken"
            continue
        register(obj)


def get_model(name: str) -> Model:
    """The registered model called ``name``; a ValueError lists the known names."""
    _load_plugins()
    if name not in _REGISTRY:
        if name in _BROKEN:
            raise ValueError(_BROKEN[name])
        known = ", ".join(sorted(_REGISTRY))
        raise ValueError(f"unknown model {name!r}; known models: {known} (see `gaitcycle models`)")
    return _REGISTRY[name]


def list_models() -> list[Model]:
    """The registered models by name (built-in, registered and installed by entry points)."""
    _load_plugins()
    for why in _BROKEN.values():
        warnings.warn(f"gaitcycle: {why}; skipped", stacklevel=2)
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


for _m in (simplest, rimless):
    register(_m)
register(compass)
register(torso3)

__all__ = ["ENTRY_POINT_GROUP", "compass", "GaitEntry", "Model", "Param", "Params", "get_model", "is_registered", "list_models",
           "register", "rimless", "simplest"]
