"""Built-in walker models and the model registry."""

from .base import GaitEntry, Model, Param
from .compass import model as compass
from .rimless import model as rimless
from .simplest import model as simplest
from .torso3 import model as torso3

_REGISTRY: dict[str, Model] = {}


def register(model: Model) -> Model:
    """Add a user model to the registry so the CLI and ``get_model`` can find it."""
    if not isinstance(model, Model):
        raise ValueError(f"register expects a Model, got {type(model).__name__}")
    _REGISTRY[model.name] = model
    return model


def get_model(name: str) -> Model:
    """The registered model called ``name``; a ValueError lists the known names."""
    if name not in _REGISTRY:
        known = ", ".join(sorted(_REGISTRY))
        raise ValueError(f"unknown model {name!r}; known models: {known} (see `gaitcycle models`)")
    return _REGISTRY[name]


def list_models() -> list[Model]:
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


for _m in (simplest, rimless):
    register(_m)
register(compass)
register(torso3)

__all__ = ["compass", "GaitEntry", "Model", "Param", "get_model", "list_models", "register", "rimless", "simplest"]
