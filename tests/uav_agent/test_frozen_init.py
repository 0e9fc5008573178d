"""fast_frozen_init: the value types it speeds up behave exactly like plain frozen dataclasses."""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass
from typing import Any

import pytest

from uav_agent.mesh.hello import Hello, MaskAnnouncement, NeighbourEntry, PlannedEntry
from uav_agent.mesh.neighbours import NeighbourRecord
from uav_agent.mesh.packet_types import PacketHeader, PacketType
from uav_agent.mesh.routing_packets import PipeLink, PipeNode
from uav_agent.mobility.mask import MaskOrientation
from uav_agent.mobility.records import (
    CandidateScore,
    Decision,
    NeighbourView,
    OwnState,
    Reason,
)
from uav_agent.radio.burst import DataBurst
from uav_agent.radio.layer import Transmission
from uav_agent.routing.base import OwnState as RoutingOwnState
from uav_agent.routing.table import RouteEntry
from uav_agent.values import fast_frozen_init, unchecked_builder

_HELLO = Hello(3, 1.5, (10.0, 20.0), (1.0, -2.0), (4, 5), tuple(range(25)), 2, 80.0, 1)
_ENTRY = NeighbourEntry(9, 12.5, 55.0, 2, True)

# Each type with the positional arguments of a full and of a minimal construction.
CASES: list[tuple[type, tuple[Any, ...], tuple[Any, ...]]] = [
    (
        Hello,
        (
            3,
            1.5,
            (10.0, 20.0),
            (1.0, -2.0),
            (4, 5),
            tuple(range(25)),
            None,
            80.0,
            1,
            (6, 7),
            MaskAnnouncement((8, 9), MaskOrientation.NORTH_SOUTH),
            (_ENTRY,),
            True,
            42,
            3,
            8,
            41,
            (100.0, 200.0),
            50.0,
            (PlannedEntry(8, (6, 8), 0),),
        ),
        (3, 1.5, (10.0, 20.0), (1.0, -2.0), (4, 5), tuple(range(25)), 2, 80.0, 1),
    ),
    (NeighbourEntry, (9, 12.5, 55.0, 2, True), (9, 12.5, 55.0, 2, False)),
    (MaskAnnouncement, ((1, 2), MaskOrientation.EAST_WEST), ((3, 4), MaskOrientation.NORTH_SOUTH)),
    (NeighbourRecord, (_HELLO, 4.0, 8.0), (_HELLO, 0.0, 4.0)),
    (
        NeighbourView,
        (5, (1.0, 2.0), (3.0, 4.0), 7.5, (9.0, 9.0), 3, 4, (9.0, 9.5), 50.0, ((1.0, 1.0),)),
        (5, (1.0, 2.0), (0.0, 0.0), 0.0, None, None),
    ),
    (OwnState, (1, (2.0, 3.0), 0.5, 20.0, (4.0, 5.0)), (1, (2.0, 3.0), 0.5, 20.0)),
    (
        CandidateScore,
        (2, (3, 4), (5.0, 6.0), True, 0.25, 1.5, 0.5, 0.375, True),
        (0, (-1, 0), (-0.5, 0.5), False, 1.0),
    ),
    (
        Decision,
        (
            (1.0, 2.0),
            Reason.BEST_CONNECTED,
            (CandidateScore(0, (0, 0), (0.5, 0.5), True, 0.0),),
            0,
            7,
        ),
        ((1.0, 2.0), Reason.KEEP),
    ),
    (PacketHeader, (PacketType.HELLO, 120, 3), (PacketType.HELLO, 0)),
    (PipeNode, (4, 55.5, 2), (0, 0.0, 0)),
    (PipeLink, (4, 9, 12.5), (1, 2, 0.0)),
    (Transmission, (1, 2, DataBurst(7, 0, 3, 1.0, 0.01, 3.0)), (0, 0, DataBurst(1, 5, 1, 0, 0, 1))),
    (
        RoutingOwnState,
        ((1.0, 2.0), (3.0, 4.0), 80.0, (5.0, 6.0), 100.0),
        ((0.0, 0.0), (0.0, 0.0), 0.0),
    ),
    (RouteEntry, (7, 3, 5, (7, 5, 0, 3), 11, 99.5), (7, None, None, (), 0, 0.0)),
]
IDS = [cls.__name__ for cls, _, _ in CASES]


def _plain_twin(cls: type) -> type:
    """The same fields as a plain frozen slotted dataclass (the generated ``__init__``)."""
    spec = [
        (f.name, f.type)
        if f.default is dataclasses.MISSING
        else (f.name, f.type, dataclasses.field(default=f.default))
        for f in dataclasses.fields(cls)
    ]
    return dataclasses.make_dataclass(cls.__name__, spec, frozen=True, slots=True)


@pytest.mark.parametrize(("cls", "full", "minimal"), CASES, ids=IDS)
def test_same_values_equality_hash_and_repr_as_a_plain_dataclass(
    cls: type, full: tuple[Any, ...], minimal: tuple[Any, ...]
) -> None:
    twin = _plain_twin(cls)
    for args in (full, minimal):
        fast, plain = cls(*args), twin(*args)
        assert dataclasses.astuple(fast) == dataclasses.astuple(plain)
        assert repr(fast) == repr(plain)
        assert hash(fast) == hash(plain)
        assert fast == cls(*args)
        assert hash(fast) == hash(cls(*args))
        names = [f.name for f in dataclasses.fields(cls)]
        # Keywords in any order build the same value.
        assert cls(**dict(reversed(list(zip(names, args, strict=False))))) == fast
    assert cls(*full) != cls(*minimal)


@pytest.mark.parametrize(("cls", "full", "minimal"), CASES, ids=IDS)
def test_same_signature_as_a_plain_dataclass(
    cls: type, full: tuple[Any, ...], minimal: tuple[Any, ...]
) -> None:
    init, plain_init = vars(cls)["__init__"], vars(_plain_twin(cls))["__init__"]
    assert inspect.signature(init) == inspect.signature(plain_init)
    assert init.__qualname__ == f"{cls.__qualname__}.__init__"


@pytest.mark.parametrize(("cls", "full", "minimal"), CASES, ids=IDS)
def test_still_immutable_and_slotted(
    cls: type, full: tuple[Any, ...], minimal: tuple[Any, ...]
) -> None:
    obj = cls(*full)
    first = dataclasses.fields(cls)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, first, minimal[0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        delattr(obj, first)
    with pytest.raises((AttributeError, TypeError)):
        setattr(obj, "not_a_field", 1)  # noqa: B010 - any name, not a typed attribute
    assert not hasattr(obj, "__dict__")
    assert getattr(obj, first) == full[0]
    # replace goes through __init__ with keywords.
    assert dataclasses.replace(obj, **{first: minimal[0]}) == cls(minimal[0], *full[1:])


@pytest.mark.parametrize(("cls", "full", "minimal"), CASES, ids=IDS)
def test_bad_arguments_raise_like_a_plain_dataclass(
    cls: type, full: tuple[Any, ...], minimal: tuple[Any, ...]
) -> None:
    twin = _plain_twin(cls)
    calls: list[tuple[tuple[Any, ...], dict[str, Any]]] = [
        (minimal[:-1], {}),
        ((*full, 0), {}),
        (minimal, {"no_such_field": 0}),
        (minimal, {dataclasses.fields(cls)[0].name: 0}),
    ]
    for args, kwargs in calls:
        with pytest.raises(TypeError) as fast_error:
            cls(*args, **kwargs)
        with pytest.raises(TypeError) as plain_error:
            twin(*args, **kwargs)
        assert str(fast_error.value) == str(plain_error.value)


def test_refuses_what_it_cannot_build_the_same() -> None:
    with pytest.raises(TypeError, match="frozen, slotted"):

        @fast_frozen_init
        @dataclass(slots=True)
        class Mutable:
            a: int

    with pytest.raises(TypeError, match="frozen, slotted"):

        @fast_frozen_init
        @dataclass(frozen=True)
        class NoSlots:
            a: int

    with pytest.raises(TypeError, match="__post_init__"):

        @fast_frozen_init
        @dataclass(frozen=True, slots=True)
        class PostInit:
            a: int

            def __post_init__(self) -> None:
                pass

    with pytest.raises(TypeError, match="plain fields"):

        @fast_frozen_init
        @dataclass(frozen=True, slots=True)
        class Factory:
            a: tuple[int, ...] = dataclasses.field(default_factory=tuple)

    with pytest.raises(TypeError, match="plain fields"):

        @fast_frozen_init
        @dataclass(frozen=True, slots=True)
        class NotInInit:
            a: int = dataclasses.field(default=0, init=False)

    with pytest.raises(TypeError, match="cannot reproduce"):

        @fast_frozen_init
        @dataclass(frozen=True, slots=True, kw_only=True)
        class KeywordsOnly:
            a: int

    with pytest.raises(TypeError, match="cannot reproduce"):

        @fast_frozen_init
        @dataclass(frozen=True, slots=True)
        class WithInitVar:
            a: int
            b: dataclasses.InitVar[int]


def test_unchecked_builder_stores_the_fields_and_skips_only_the_check() -> None:
    @dataclass(frozen=True, slots=True)
    class Checked:
        a: int
        b: float = 2.5

        def __post_init__(self) -> None:
            if self.a < 0:
                raise ValueError("a < 0")

    build = unchecked_builder(Checked)
    assert build(3) == Checked(3) and build(3, 1.0) == Checked(3, 1.0)
    assert build(-1).a == -1  # the check is what it leaves out
    with pytest.raises(ValueError):
        Checked(-1)  # the class itself still checks
    with pytest.raises(dataclasses.FrozenInstanceError):
        build(1).a = 2  # type: ignore[misc]

    @dataclass
    class Mutable:
        a: int

    with pytest.raises(TypeError, match="frozen, slotted"):
        unchecked_builder(Mutable)
