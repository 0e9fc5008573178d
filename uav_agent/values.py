"""Frozen dataclasses that are cheap to build: :func:`fast_frozen_init`.

The cores build small immutable values (Hellos, neighbour records, mobility views and
decisions) by the million in an engine run; this keeps them frozen dataclasses while
halving what each construction costs.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

_T = TypeVar("_T", bound="DataclassInstance")


def fast_frozen_init(cls: type[_T]) -> type[_T]:
    """Give a frozen, slotted dataclass an ``__init__`` that writes its slots directly.

    Use it above ``@dataclass(frozen=True, slots=True)``. A frozen dataclass's own
    ``__init__`` sets each field with ``object.__setattr__(self, name, value)`` (a global
    and an attribute lookup, then an attribute search through the class), about 110 ns a
    field; the engine builds these values by the million, so that is several per cent of a
    run. Calling each slot descriptor's ``__set__`` (bound once, here) does the same store
    in about 50 ns. Everything else is the dataclass's: the same parameters (names, order,
    defaults, keywords), and assigning an attribute afterwards still raises
    ``FrozenInstanceError``; eq, hash, repr, ``fields`` and ``replace`` are untouched.

    Only plain fields of the class itself are supported (no ``default_factory``,
    ``init=False``, ``InitVar``, ``kw_only`` or ``__post_init__``): anything else raises
    TypeError at import time rather than silently building a different object.
    """
    _require_frozen_slotted(cls, "fast_frozen_init")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: fast_frozen_init does not run __post_init__")
    namespace, args, body = _slot_stores(cls, "fast_frozen_init")
    # Generated source, as dataclasses itself does: a signature cannot be built otherwise
    # without *args/**kwargs, which would cost more than the stores saved.
    source = f"def __init__({', '.join(args)}):\n" + ("\n".join(body) or "    pass") + "\n"
    exec(source, namespace)  # source built from field names only
    init = namespace["__init__"]
    old_init = cls.__dict__["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__module__ = cls.__module__
    init.__annotations__ = dict(old_init.__annotations__)
    init.__doc__ = old_init.__doc__
    if inspect.signature(init) != inspect.signature(old_init):  # InitVar, kw_only, ...
        raise TypeError(f"{cls.__name__}: fast_frozen_init cannot reproduce its __init__")
    setattr(cls, "__init__", init)  # noqa: B010 - mypy rejects assigning to a method
    return cls


def unchecked_builder(cls: type[_T]) -> Callable[..., _T]:
    """A function that builds a frozen, slotted dataclass ``cls`` from its fields in order,
    positionally, storing them as :func:`fast_frozen_init` does but without running
    ``cls.__post_init__``: for values derived from an instance that passed it (a part of
    one, the same one a step further), which pass it by construction. Every other call
    goes through the class, check and all."""
    _require_frozen_slotted(cls, "unchecked_builder")
    namespace, args, body = _slot_stores(cls, "unchecked_builder")
    namespace["_new"] = object.__new__
    namespace["_cls"] = cls
    source = (
        f"def build({', '.join(args[1:])}):\n    self = _new(_cls)\n"
        + "".join(line + "\n" for line in body)
        + "    return self\n"
    )
    exec(source, namespace)  # source built from field names only
    build: Callable[..., _T] = namespace["build"]
    build.__qualname__ = f"{cls.__qualname__} (unchecked)"
    build.__module__ = cls.__module__
    return build


def _require_frozen_slotted(cls: type, who: str) -> None:
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__}: {who} needs a frozen, slotted dataclass")


def _slot_stores(cls: type, who: str) -> tuple[dict[str, Any], list[str], list[str]]:
    """For generated constructors of ``cls``: the namespace (each field's slot setter and
    default), the parameter list (``self`` first) and one store line per field. Raises
    TypeError for anything but plain fields in slots of ``cls`` itself."""
    namespace: dict[str, Any] = {}
    args, body = ["self"], []
    for k, f in enumerate(dataclasses.fields(cls)):
        if not f.init or f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: {who} takes plain fields")
        slot = cls.__dict__.get(f.name)
        if not inspect.ismemberdescriptor(slot):  # e.g. a field inherited from a base
            raise TypeError(f"{cls.__name__}.{f.name}: {who} needs its own slot")
        setter: Callable[[Any, Any], None] = slot.__set__
        namespace[f"_set{k}"] = setter
        if f.default is dataclasses.MISSING:
            args.append(f.name)
        else:
            namespace[f"_default{k}"] = f.default
            args.append(f"{f.name}=_default{k}")
        body.append(f"    _set{k}(self, {f.name})")
    return namespace, args, body
