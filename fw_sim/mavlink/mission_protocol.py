"""The MAVLink mission protocol (upload, download, clear, set current) as a sans-IO state machine.

Specification: https://mavlink.io/en/services/mission.html. The vehicle is the protocol's server:
ground stations start every operation, the vehicle answers. Everything that affects the
transaction state lives in this file (h11's rule), and the transitions are data:
``TRANSITIONS[(state, event)] -> (action, next state)``; a pair missing from the table is a
protocol error, which is counted and ignored, never raised.

Inputs are ``handle_message(msg, peer, now)`` (a decoded pymavlink message and the adapter's
hashable peer address) and ``handle_timer(now)``; both return ``(message, destination)`` pairs
to send, where the destination is a peer or ``BROADCAST`` (``None``: every known peer, as the
vehicle endpoint defines it). ``get_timer()`` is the next absolute deadline.

Each mission type (flight plan, fence, rally) has its own transaction slot and its own stored
plan, because the spec requires the types to be "stored and handled separately/independently".
Per slot the transaction is one of (the full table is ``TRANSITIONS``)::

             MISSION_COUNT n > 0                  last item accepted: plan replaced, ACCEPTED
      IDLE ----------------------> RECEIVING ---> IDLE
      |  ^                          |  ^   |      bad item or retries used up: error ACK;
      |  | GCS's MISSION_ACK,       |  |   +----> the uploader cancels: no ACK; old plan kept
      |  | bad seq, idle timeout    +--+ next item, re-request
      v  |
      SENDING    MISSION_REQUEST_LIST -> MISSION_COUNT; a MISSION_COUNT moves on to RECEIVING

Items a download asks for are served from the committed plan in any state but RECEIVING, so
SENDING is bookkeeping (it ends on the GCS's MISSION_ACK) and never blocks a second GCS that
downloads at the same time. An upload collects items in its RECEIVING state and swaps them into
the ``MissionStore`` only when the last one is accepted: a rejected, cancelled or timed-out upload
leaves the old plan untouched, as the spec's "Mission update must be robust!" demands.

Per-autopilot differences the mavlink.io page documents (ArduPilot's item 0 is home, NACKs that
do not end an upload, no explicit cancellation, no clearing while a mission runs) are fields of
``MissionFlavour``; ``MissionFlavour.GENERIC`` follows the spec to the letter.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Final, Protocol, TypeAlias, runtime_checkable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fw_sim.autopilot.mission import ACCEPTED_COMMANDS, Cmd, MissionItem, MissionStore, MissionType
from fw_sim.mavlink.guard import valid_alt

log = logging.getLogger(__name__)

# The vehicle endpoint sends a message whose destination is None to every peer it knows; the
# spec wants MISSION_CURRENT and the set-current failure STATUSTEXT broadcast.
BROADCAST: Final = None

Outgoing: TypeAlias = tuple[Any, Hashable | None]

UINT16_MAX: Final = 0xFFFF
INT32_MIN: Final = -(2**31)
INT32_MAX: Final = 2**31 - 1
MAV_COMP_ID_ALL: Final = 0
MAV_SEVERITY_WARNING: Final = 4


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT, the ``type`` of a MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class Frame(enum.IntEnum):
    """The MAV_FRAME values a mission item may use here."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


# In MISSION_ITEM_INT, x and y of every global frame are degE7: the page notes that the non-INT
# global frames "should" carry unscaled values but that flight stacks assume encoding, and an
# unscaled latitude in an int32 is useless anyway.
GLOBAL_FRAMES: Final = frozenset(
    {
        Frame.GLOBAL,
        Frame.GLOBAL_RELATIVE_ALT,
        Frame.GLOBAL_INT,
        Frame.GLOBAL_RELATIVE_ALT_INT,
        Frame.GLOBAL_TERRAIN_ALT,
        Frame.GLOBAL_TERRAIN_ALT_INT,
    }
)
# The page: "ArduPilot and PX4 both only support global frames in MAVLink commands"; MAV_FRAME_
# MISSION marks items whose param5/6 are not positions (DO_JUMP, DO_CHANGE_SPEED).
SUPPORTED_FRAMES: Final = GLOBAL_FRAMES | {Frame.MISSION}

# Commands whose x/y are a latitude/longitude, so out-of-range values are INVALID_PARAM5_X/6_Y.
# Other commands may use param5/6 freely, so they are not range-checked.
POSITIONAL_COMMANDS: Final = frozenset(
    {
        Cmd.NAV_WAYPOINT,
        Cmd.NAV_LOITER_UNLIM,
        Cmd.NAV_LOITER_TURNS,
        Cmd.NAV_LOITER_TIME,
        Cmd.NAV_LAND,
        Cmd.NAV_TAKEOFF,
        Cmd.NAV_LOITER_TO_ALT,
        Cmd.DO_SET_HOME,
        Cmd.DO_REPOSITION,
        Cmd.FENCE_POLYGON_VERTEX_INCLUSION,
        Cmd.FENCE_POLYGON_VERTEX_EXCLUSION,
        Cmd.FENCE_CIRCLE_INCLUSION,
        Cmd.FENCE_CIRCLE_EXCLUSION,
        Cmd.NAV_RALLY_POINT,
    }
)
LAT_LIMIT_E7: Final = 900_000_000
LON_LIMIT_E7: Final = 1_800_000_000

PLAN_TYPES: Final = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)


# --- the vehicle side ---------------------------------------------------------------------------


class MissionHost(Protocol):
    """What the protocol needs from the vehicle (its navigator); the protocol only calls it."""

    def home_item(self) -> MissionItem:
        """Home as a MISSION_ITEM_INT-shaped item (seq 0), for flavours whose item 0 is home."""
        ...

    def on_plan_replaced(self, mission_type: MissionType) -> None:
        """Called after an upload completed or a clear, once per concrete mission type."""
        ...

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current mission item; False if it is not a valid item."""
        ...

    def current_seq(self) -> int: ...


@runtime_checkable
class MissionRunState(Protocol):
    """Optional host extension: a host that has it lets ArduPilot refuse to clear a running plan."""

    def mission_running(self) -> bool: ...


@dataclass(frozen=True, slots=True)
class MissionFlavour:
    """Per-autopilot conventions of the mission protocol that show on the wire.

    ``GENERIC`` is the mavlink.io specification; ``ARDUPILOT`` follows the page's list of
    ArduPilot's differences (and ArduPilot's MissionItemProtocol.cpp for timings).
    """

    name: str
    item0_is_home: bool
    """Flight-plan item 0 is home: downloads answer seq 0 with ``host.home_item()`` and an empty
    plan downloads as one item (home). The uploaded item 0 is stored as given."""
    out_of_sequence_nack: bool
    """An item other than the requested one gets MISSION_ACK(INVALID_SEQUENCE) and the upload
    stays open (ArduPilot: "a NACK does not terminate the upload"). Otherwise the spec: the
    expected item is re-requested and the stray one dropped; seq >= count is an error."""
    accepts_cancel: bool
    """An error MISSION_ACK from the uploading GCS cancels its upload (spec's Canceling
    Operations). ArduPilot: "Explicit cancellation of operations is not supported"."""
    legacy_request_gets_legacy_item: bool
    """MISSION_REQUEST is answered with a float MISSION_ITEM (ArduPilot); the spec says to answer
    "as though it received MISSION_REQUEST_INT", i.e. with MISSION_ITEM_INT."""
    refuse_clear_while_running: bool
    """MISSION_CLEAR_ALL of the flight plan is refused (MAV_MISSION_ERROR) while the host reports
    the mission running (ArduPilot: "A mission cannot be cleared while it is being executed");
    needs a host with ``mission_running()``."""
    item_timeout: float
    """Seconds without the requested item before it is requested again."""
    max_retries: int
    """Re-requests of one item before the upload is given up with OPERATION_CANCELLED."""
    download_timeout: float
    """Seconds without a request after which a download is forgotten (bookkeeping only)."""

    # Filled in below; the vehicle endpoint picks them as MissionFlavour.ARDUPILOT / .GENERIC.
    ARDUPILOT: ClassVar[MissionFlavour]
    GENERIC: ClassVar[MissionFlavour]

    @property
    def upload_give_up_after(self) -> float:
        """Seconds from the last request answered to the give-up ack (derived, never stale)."""
        return self.item_timeout * (self.max_retries + 1)


GENERIC: Final = MissionFlavour(
    name="generic",
    item0_is_home=False,
    out_of_sequence_nack=False,
    accepts_cancel=True,
    legacy_request_gets_legacy_item=False,
    refuse_clear_while_running=False,
    # The spec's "Timeouts and Retries": mission items 250 ms, 5 retries.
    item_timeout=0.25,
    max_retries=5,
    # The spec's default timeout (1500 ms) times the retries a GCS is allowed, plus one.
    download_timeout=1.5 * 6,
)
ARDUPILOT: Final = MissionFlavour(
    name="ardupilot",
    item0_is_home=True,
    out_of_sequence_nack=True,
    accepts_cancel=False,
    legacy_request_gets_legacy_item=True,
    refuse_clear_while_running=True,
    # MissionItemProtocol::update(): re-request after 1000 ms, give up 8000 ms after the last
    # item arrived, i.e. 7 re-requests then OPERATION_CANCELLED at 8 s.
    item_timeout=1.0,
    max_retries=7,
    download_timeout=1.5 * 6,
)
MissionFlavour.ARDUPILOT = ARDUPILOT
MissionFlavour.GENERIC = GENERIC
MISSION_FLAVOURS: Final[dict[str, MissionFlavour]] = {f.name: f for f in (ARDUPILOT, GENERIC)}


# --- transaction state ----------------------------------------------------------------------


class TxState(enum.Enum):
    IDLE = "idle"
    RECEIVING = "receiving"
    SENDING = "sending"


@dataclass(frozen=True, slots=True)
class PeerAddress:
    """Who a transaction is with: the adapter's address plus the MAVLink source ids."""

    link: Hashable
    sysid: int
    compid: int


@dataclass(frozen=True, slots=True)
class CompletedUpload:
    """The last upload accepted in a slot, kept so that a resent final item (our ACCEPTED was
    lost, the GCS retries its last item) is answered with ACCEPTED again rather than an error."""

    peer: PeerAddress
    last_seq: int


@dataclass(frozen=True, slots=True)
class Idle:
    kind: ClassVar[TxState] = TxState.IDLE
    completed: CompletedUpload | None = None


@dataclass(frozen=True, slots=True)
class Receiving:
    """An upload: items 0..next_seq-1 received, ``next_seq`` requested, due by ``deadline``."""

    kind: ClassVar[TxState] = TxState.RECEIVING
    peer: PeerAddress
    mission_type: MissionType
    count: int
    next_seq: int
    deadline: float
    retries: int
    items: tuple[MissionItem, ...] = ()
    # The GCS answered with a float MISSION_ITEM: ask it with MISSION_REQUEST from then on, as
    # such a GCS may not know MISSION_REQUEST_INT ("support MISSION_ITEM ... in the same way").
    legacy: bool = False


@dataclass(frozen=True, slots=True)
class Sending:
    """A download announced with MISSION_COUNT, ended by the GCS's MISSION_ACK."""

    kind: ClassVar[TxState] = TxState.SENDING
    peer: PeerAddress
    mission_type: MissionType
    count: int
    deadline: float


Transaction: TypeAlias = Idle | Receiving | Sending


class TxEvent(enum.Enum):
    """Inputs to one slot, after classification of the message against the slot's state."""

    UPLOAD_COUNT = "MISSION_COUNT 1..capacity"
    UPLOAD_EMPTY = "MISSION_COUNT 0"
    UPLOAD_TOO_BIG = "MISSION_COUNT > capacity"
    ITEM_NEXT = "requested item, valid, more to come"
    ITEM_LAST = "requested item, valid, the last"
    ITEM_INVALID = "requested item, rejected"
    ITEM_OUT_OF_SEQUENCE = "uploader's item other than the requested"
    ITEM_BEYOND_COUNT = "uploader's item with seq >= count"
    ITEM_FOREIGN = "item from another peer during an upload"
    ITEM_REPEAT_LAST = "final item of the completed upload again"
    ITEM_UNSOLICITED = "item with no upload"
    DOWNLOAD_LIST = "MISSION_REQUEST_LIST"
    DOWNLOAD_ITEM = "MISSION_REQUEST(_INT), valid seq"
    DOWNLOAD_BAD_SEQ = "MISSION_REQUEST(_INT), invalid seq"
    PEER_ACK = "MISSION_ACK from the transaction's peer"
    STRAY_ACK = "MISSION_ACK with nothing to end"
    CLEAR = "MISSION_CLEAR_ALL"
    CLEAR_REFUSED = "MISSION_CLEAR_ALL while the mission runs"
    BUSY = "request during an upload"
    TIMER_RETRY = "item timeout, retries left"
    TIMER_GIVE_UP = "item timeout, no retries left"
    TIMER_EXPIRE = "download idle timeout"


class Action(enum.Enum):
    START_UPLOAD = "request item 0"
    CLEAR_BY_UPLOAD = "empty the plan, ACK ACCEPTED"
    REJECT_COUNT = "ACK NO_SPACE"
    ACCEPT_ITEM = "keep item, request the next"
    COMMIT_UPLOAD = "replace the plan, ACK ACCEPTED"
    REJECT_ITEM = "ACK the item's error"
    OUT_OF_SEQUENCE = "re-request the expected item (or NACK)"
    DENY = "ACK DENIED"
    REACK_LAST = "ACK ACCEPTED again"
    NACK_UNSOLICITED = "ACK ERROR"
    SEND_COUNT = "MISSION_COUNT"
    SEND_ITEM = "MISSION_ITEM_INT"
    NACK_SEQ = "ACK INVALID_SEQUENCE"
    FINISH_DOWNLOAD = "download done"
    CANCEL_UPLOAD = "drop the upload"
    IGNORE = "count and ignore"
    CLEAR = "empty the plan"
    REFUSE_CLEAR = "ACK ERROR"
    REREQUEST = "request the item again"
    ABANDON_UPLOAD = "ACK OPERATION_CANCELLED"
    FORGET_DOWNLOAD = "forget the download"


_I, _R, _S = TxState.IDLE, TxState.RECEIVING, TxState.SENDING
E, A = TxEvent, Action

TRANSITIONS: Final[dict[tuple[TxState, TxEvent], tuple[Action, TxState]]] = {
    # --- IDLE
    (_I, E.UPLOAD_COUNT): (A.START_UPLOAD, _R),
    (_I, E.UPLOAD_EMPTY): (A.CLEAR_BY_UPLOAD, _I),
    (_I, E.UPLOAD_TOO_BIG): (A.REJECT_COUNT, _I),
    (_I, E.ITEM_REPEAT_LAST): (A.REACK_LAST, _I),
    (_I, E.ITEM_UNSOLICITED): (A.NACK_UNSOLICITED, _I),
    (_I, E.DOWNLOAD_LIST): (A.SEND_COUNT, _S),
    (_I, E.DOWNLOAD_ITEM): (A.SEND_ITEM, _I),
    (_I, E.DOWNLOAD_BAD_SEQ): (A.NACK_SEQ, _I),
    (_I, E.STRAY_ACK): (A.IGNORE, _I),
    (_I, E.CLEAR): (A.CLEAR, _I),
    (_I, E.CLEAR_REFUSED): (A.REFUSE_CLEAR, _I),
    # --- RECEIVING: the uploader may restart or abort; everyone else is denied until it ends.
    (_R, E.UPLOAD_COUNT): (A.START_UPLOAD, _R),
    (_R, E.UPLOAD_EMPTY): (A.CLEAR_BY_UPLOAD, _I),
    (_R, E.UPLOAD_TOO_BIG): (A.REJECT_COUNT, _I),
    (_R, E.ITEM_NEXT): (A.ACCEPT_ITEM, _R),
    (_R, E.ITEM_LAST): (A.COMMIT_UPLOAD, _I),
    (_R, E.ITEM_INVALID): (A.REJECT_ITEM, _I),
    (_R, E.ITEM_OUT_OF_SEQUENCE): (A.OUT_OF_SEQUENCE, _R),
    (_R, E.ITEM_BEYOND_COUNT): (A.REJECT_ITEM, _I),
    (_R, E.ITEM_FOREIGN): (A.DENY, _R),
    (_R, E.BUSY): (A.DENY, _R),
    (_R, E.PEER_ACK): (A.CANCEL_UPLOAD, _I),
    (_R, E.STRAY_ACK): (A.IGNORE, _R),
    (_R, E.TIMER_RETRY): (A.REREQUEST, _R),
    (_R, E.TIMER_GIVE_UP): (A.ABANDON_UPLOAD, _I),
    # --- SENDING: bookkeeping only; a new upload or a clear makes the download moot.
    (_S, E.UPLOAD_COUNT): (A.START_UPLOAD, _R),
    (_S, E.UPLOAD_EMPTY): (A.CLEAR_BY_UPLOAD, _I),
    (_S, E.UPLOAD_TOO_BIG): (A.REJECT_COUNT, _S),
    (_S, E.ITEM_UNSOLICITED): (A.NACK_UNSOLICITED, _S),
    (_S, E.DOWNLOAD_LIST): (A.SEND_COUNT, _S),
    (_S, E.DOWNLOAD_ITEM): (A.SEND_ITEM, _S),
    # "An error ... must cancel the operation": a bad seq ends the download (the downloader can
    # still ask again; requests are served in IDLE too).
    (_S, E.DOWNLOAD_BAD_SEQ): (A.NACK_SEQ, _I),
    (_S, E.PEER_ACK): (A.FINISH_DOWNLOAD, _I),
    (_S, E.STRAY_ACK): (A.IGNORE, _S),
    (_S, E.CLEAR): (A.CLEAR, _I),
    (_S, E.CLEAR_REFUSED): (A.REFUSE_CLEAR, _S),
    (_S, E.TIMER_EXPIRE): (A.FORGET_DOWNLOAD, _I),
}
del E, A


@dataclass(frozen=True, slots=True)
class _Input:
    """One classified input to a slot, with what its action needs."""

    event: TxEvent
    peer: PeerAddress
    mission_type: MissionType
    seq: int = 0
    count: int = 0
    item: MissionItem | None = None
    result: MissionResult = MissionResult.ACCEPTED
    legacy: bool = False
    # MISSION_ACK.mission_type of any reply: the slot's type, or ALL for a clear of everything.
    ack_type: int | None = None


@dataclass(slots=True)
class MissionProtocolStats:
    """Counters for tests and logs."""

    uploads_started: int = 0
    uploads_completed: int = 0
    uploads_rejected: int = 0  # ended by an error MISSION_ACK from us (NO_SPACE, UNSUPPORTED...)
    uploads_timed_out: int = 0
    uploads_cancelled: int = 0  # by the uploader's error MISSION_ACK
    rerequests: int = 0  # timer-driven re-requests
    out_of_sequence: int = 0
    reacks: int = 0
    downloads_started: int = 0
    downloads_completed: int = 0
    downloads_abandoned: int = 0
    items_sent: int = 0
    bad_requests: int = 0  # download requests for a seq that does not exist
    clears: int = 0  # MISSION_CLEAR_ALL and MISSION_COUNT 0 that emptied a plan
    clears_refused: int = 0
    denied: int = 0
    unsupported_type: int = 0
    set_current_ok: int = 0
    set_current_failed: int = 0
    not_for_us: int = 0
    malformed: int = 0
    stray: int = 0  # well formed but unexpected here (an ACK or item with no transaction)
    ignored: int = 0  # not a message of this protocol
    unexpected: int = 0  # a (state, event) pair the table does not have


# --- field access: decoded messages are trusted for nothing --------------------------------


def _uint(msg: Any, name: str, bits: int) -> int | None:
    value = getattr(msg, name, None)
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    return value if 0 <= value < (1 << bits) else None


def _int32(msg: Any, name: str) -> int | None:
    value = getattr(msg, name, None)
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    return value if INT32_MIN <= value <= INT32_MAX else None


def _float(msg: Any, name: str) -> float | None:
    value = getattr(msg, name, None)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _mission_type_field(msg: Any) -> int | None:
    # A MAVLink 1 message has no mission_type on the wire; the spec: MAVLink 1 implies MISSION.
    if getattr(msg, "mission_type", None) is None:
        return int(MissionType.MISSION)
    return _uint(msg, "mission_type", 8)


def _call_int(msg: Any, name: str) -> int | None:
    fn = getattr(msg, name, None)
    if not callable(fn):
        return None
    value = fn()
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _msg_type(msg: Any) -> str | None:
    fn = getattr(msg, "get_type", None)
    if not callable(fn):
        return None
    value = fn()
    return value if isinstance(value, str) else None


def _scale_xy(value: float, frame: int) -> int | None:
    """A float MISSION_ITEM x/y as the int32 MISSION_ITEM_INT carries (degE7 in global frames,
    as-is otherwise); None if it cannot be represented."""
    if not math.isfinite(value):
        return None
    scaled = round(value * 1e7) if frame in GLOBAL_FRAMES else round(value)
    return scaled if INT32_MIN <= scaled <= INT32_MAX else None


def _unscale_xy(value: int, frame: int) -> float:
    return value / 1e7 if frame in GLOBAL_FRAMES else float(value)


def _item_from_msg(
    msg: Any, mission_type: MissionType, legacy: bool
) -> tuple[MissionItem, MissionResult] | None:
    """The item a MISSION_ITEM(_INT) carries and whether it is acceptable; None if malformed."""
    seq = _uint(msg, "seq", 16)
    frame = _uint(msg, "frame", 8)
    command = _uint(msg, "command", 16)
    current = _uint(msg, "current", 8)
    autocontinue = _uint(msg, "autocontinue", 8)
    params = [_float(msg, f"param{i}") for i in (1, 2, 3, 4)]
    z = _float(msg, "z")
    if (
        seq is None
        or frame is None
        or command is None
        or current is None
        or autocontinue is None
        or z is None
    ):
        return None
    p1, p2, p3, p4 = params
    if p1 is None or p2 is None or p3 is None or p4 is None:
        return None
    result = MissionResult.ACCEPTED
    if legacy:
        fx, fy = _float(msg, "x"), _float(msg, "y")
        if fx is None or fy is None:
            return None
        sx, sy = _scale_xy(fx, frame), _scale_xy(fy, frame)
        # An unrepresentable coordinate is the item's fault, not the message's: answer it with
        # the spec's per-parameter error if it is the requested item.
        if sy is None:
            result = MissionResult.INVALID_PARAM6_Y
        if sx is None:
            result = MissionResult.INVALID_PARAM5_X
        x, y = (0 if sx is None else sx), (0 if sy is None else sy)
    else:
        ix, iy = _int32(msg, "x"), _int32(msg, "y")
        if ix is None or iy is None:
            return None
        x, y = ix, iy
    item = MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=current,
        autocontinue=autocontinue,
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        x=x,
        y=y,
        z=z,
        mission_type=int(mission_type),
    )
    if result is MissionResult.ACCEPTED:
        result = validate_item(item, mission_type)
    return item, result


def validate_item(item: MissionItem, mission_type: MissionType) -> MissionResult:
    """MAV_MISSION_RESULT for one uploaded item: command first, then frame, then position, then
    the parameters the navigator reads, the order ArduPilot's AP_Mission checks them in.

    A position is checked in every frame (AP_Mission checks the latitude and longitude of any
    command stored as a Location); the altitude as AP_Mission does (NaN or |z| >= 83 km is
    INVALID_PARAM7), except for fence vertices, whose z is unused. Parameters no code here reads
    (a waypoint's yaw, which QGroundControl sends as NaN) are stored as given."""
    if item.command not in ACCEPTED_COMMANDS.get(mission_type, frozenset()):
        return MissionResult.UNSUPPORTED
    if item.frame not in SUPPORTED_FRAMES:
        return MissionResult.UNSUPPORTED_FRAME
    if item.command in POSITIONAL_COMMANDS:
        if not -LAT_LIMIT_E7 <= item.x <= LAT_LIMIT_E7:
            return MissionResult.INVALID_PARAM5_X
        if not -LON_LIMIT_E7 <= item.y <= LON_LIMIT_E7:
            return MissionResult.INVALID_PARAM6_Y
        if mission_type is not MissionType.FENCE and not valid_alt(item.z):
            return MissionResult.INVALID_PARAM7
    if mission_type is MissionType.MISSION:
        return _check_params(item)
    return MissionResult.ACCEPTED


# Per command, the parameters the navigator reads: (index 1-4, lowest, highest). A value that is
# not finite or outside the range is INVALID_PARAMn. The ranges are what ArduPilot stores them in.
_PARAM_RANGES: Final[dict[int, tuple[tuple[int, float, float], ...]]] = {
    Cmd.NAV_WAYPOINT: ((2, -1e6, 1e6),),  # acceptance radius, m
    Cmd.NAV_LOITER_UNLIM: ((3, -65535.0, 65535.0),),  # radius, m; negative: counter-clockwise
    Cmd.NAV_LOITER_TIME: ((1, 0.0, 65535.0), (3, -65535.0, 65535.0)),  # seconds, radius
    Cmd.NAV_LOITER_TURNS: ((1, 0.0, 65535.0), (3, -65535.0, 65535.0)),  # turns, radius
    Cmd.DO_JUMP: ((1, 0.0, 65535.0), (2, -32768.0, 32767.0)),  # target seq, repeats
    Cmd.DO_CHANGE_SPEED: ((2, -1e6, 1e6),),  # speed, m/s (<= 0: no change)
    Cmd.DO_SET_HOME: ((1, -1e6, 1e6),),  # 1: here
}
_PARAM_ERRORS: Final = {
    1: MissionResult.INVALID_PARAM1,
    2: MissionResult.INVALID_PARAM2,
    3: MissionResult.INVALID_PARAM3,
    4: MissionResult.INVALID_PARAM4,
}


def _check_params(item: MissionItem) -> MissionResult:
    values = (item.param1, item.param2, item.param3, item.param4)
    for index, low, high in _PARAM_RANGES.get(item.command, ()):
        value = values[index - 1]
        if not (math.isfinite(value) and low <= value <= high):
            return _PARAM_ERRORS[index]
    return MissionResult.ACCEPTED


# An action's result: the new state (None: keep the state, or go idle if the table says so) and
# the messages to send.
_Step: TypeAlias = tuple[Transaction | None, list[Outgoing]]
ActionFn: TypeAlias = Callable[[Transaction, _Input, float], _Step]


class MissionProtocol:
    """The vehicle (server) side of the mission protocol for one vehicle."""

    def __init__(
        self,
        store: MissionStore,
        host: MissionHost,
        flavour: MissionFlavour,
        own_sysid: int,
        own_compid: int = 1,
        *,
        item_timeout: float | None = None,
        max_retries: int | None = None,
        download_timeout: float | None = None,
    ) -> None:
        self.store = store
        self.host = host
        self.flavour = flavour
        self.own_sysid = own_sysid
        self.own_compid = own_compid
        self.item_timeout = flavour.item_timeout if item_timeout is None else item_timeout
        self.max_retries = flavour.max_retries if max_retries is None else max_retries
        self.download_timeout = (
            flavour.download_timeout if download_timeout is None else download_timeout
        )
        self.stats = MissionProtocolStats()
        self._slots: dict[MissionType, Transaction] = {t: Idle() for t in PLAN_TYPES}
        self._handlers: dict[str, Callable[[Any, PeerAddress, float], list[Outgoing]]] = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }
        self._actions: dict[Action, ActionFn] = {
            Action.START_UPLOAD: self._start_upload,
            Action.CLEAR_BY_UPLOAD: self._clear_by_upload,
            Action.REJECT_COUNT: self._reject_count,
            Action.ACCEPT_ITEM: self._accept_item,
            Action.COMMIT_UPLOAD: self._commit_upload,
            Action.REJECT_ITEM: self._reject_item,
            Action.OUT_OF_SEQUENCE: self._out_of_sequence,
            Action.DENY: self._deny,
            Action.REACK_LAST: self._reack_last,
            Action.NACK_UNSOLICITED: self._nack_unsolicited,
            Action.SEND_COUNT: self._send_count,
            Action.SEND_ITEM: self._send_item,
            Action.NACK_SEQ: self._nack_seq,
            Action.FINISH_DOWNLOAD: self._finish_download,
            Action.CANCEL_UPLOAD: self._cancel_upload,
            Action.IGNORE: self._ignore,
            Action.CLEAR: self._clear,
            Action.REFUSE_CLEAR: self._refuse_clear,
            Action.REREQUEST: self._rerequest,
            Action.ABANDON_UPLOAD: self._abandon_upload,
            Action.FORGET_DOWNLOAD: self._forget_download,
        }

    # --- public API -----------------------------------------------------------------------

    def handle_message(self, msg: Any, peer: Hashable, now: float) -> list[Outgoing]:
        """Feed one decoded message from ``peer``; returns the (message, destination) to send."""
        kind = _msg_type(msg)
        handler = self._handlers.get(kind) if kind is not None else None
        if handler is None:
            self.stats.ignored += 1
            return []
        src_sys = _call_int(msg, "get_srcSystem")
        src_comp = _call_int(msg, "get_srcComponent")
        target_sys = _uint(msg, "target_system", 8)
        target_comp = _uint(msg, "target_component", 8)
        if src_sys is None or src_comp is None or target_sys is None or target_comp is None:
            self.stats.malformed += 1
            return []
        # 0 is the broadcast system / component (MAVLink routing); MAVProxy addresses
        # component 0 by default.
        if target_sys not in (0, self.own_sysid) or target_comp not in (
            MAV_COMP_ID_ALL,
            self.own_compid,
        ):
            self.stats.not_for_us += 1
            return []
        return handler(msg, PeerAddress(peer, src_sys & 0xFF, src_comp & 0xFF), now)

    def handle_timer(self, now: float) -> list[Outgoing]:
        """Run whatever is due at ``now`` (re-requests, give-ups, forgotten downloads)."""
        out: list[Outgoing] = []
        for mission_type in PLAN_TYPES:
            state = self._slots[mission_type]
            if isinstance(state, Receiving) and now >= state.deadline:
                event = (
                    TxEvent.TIMER_RETRY
                    if state.retries < self.max_retries
                    else TxEvent.TIMER_GIVE_UP
                )
                out += self._run(_Input(event, state.peer, mission_type), now)
            elif isinstance(state, Sending) and now >= state.deadline:
                out += self._run(_Input(TxEvent.TIMER_EXPIRE, state.peer, mission_type), now)
        return out

    def get_timer(self) -> float | None:
        """The next absolute deadline, or None when every slot is idle."""
        deadlines = [s.deadline for s in self._slots.values() if not isinstance(s, Idle)]
        return min(deadlines) if deadlines else None

    def transaction(self, mission_type: MissionType) -> Transaction:
        return self._slots[mission_type]

    def state(self, mission_type: MissionType) -> TxState:
        return self._slots[mission_type].kind

    @property
    def idle(self) -> bool:
        return all(isinstance(s, Idle) for s in self._slots.values())

    def download_count(self, mission_type: MissionType) -> int:
        """MISSION_COUNT of a download: ArduPilot always has item 0 (home) in the flight plan."""
        n = len(self.store.items(mission_type))
        if self.flavour.item0_is_home and mission_type is MissionType.MISSION:
            return max(n, 1)
        return n

    def mission_total(self) -> int:
        """MISSION_CURRENT.total: items in the flight plan, "excluding home if the autopilot
        stores home as part of the mission", UINT16_MAX when there is no mission."""
        n = len(self.store.items(MissionType.MISSION))
        if self.flavour.item0_is_home:
            n -= 1
        return min(n, UINT16_MAX - 1) if n > 0 else UINT16_MAX

    # --- the table driver -------------------------------------------------------------------

    def _run(self, inp: _Input, now: float) -> list[Outgoing]:
        mission_type = inp.mission_type
        state = self._slots[mission_type]
        entry = TRANSITIONS.get((state.kind, inp.event))
        if entry is None:
            self.stats.unexpected += 1
            log.debug(
                "mission %s: no transition for %s in %s", mission_type.name, inp.event, state.kind
            )
            return []
        action, next_kind = entry
        new_state, out = self._actions[action](state, inp, now)
        if new_state is None:
            new_state = state if next_kind is state.kind else Idle()
        # The table is the truth; an action producing another state is a bug in this file.
        assert new_state.kind is next_kind, (state.kind, inp.event, new_state.kind)
        if new_state.kind is not state.kind:
            log.debug(
                "mission %s: %s --%s/%s--> %s",
                mission_type.name,
                state.kind.value,
                inp.event.name,
                action.name,
                new_state.kind.value,
            )
        self._slots[mission_type] = new_state
        return out

    def _plan_type(
        self, raw: int | None, peer: PeerAddress
    ) -> tuple[MissionType | None, list[Outgoing]]:
        """The slot a message's mission_type names, or the UNSUPPORTED reply if none."""
        if raw is None:
            self.stats.malformed += 1
            return None, []
        if raw in (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY):
            return MissionType(raw), []
        self.stats.unsupported_type += 1
        return None, [self._ack(peer, MissionResult.UNSUPPORTED, raw)]

    # --- message handlers: classify into an event, then run the table -----------------------

    def _on_count(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        count = _uint(msg, "count", 16)
        if count is None:
            self.stats.malformed += 1
            return []
        mission_type, err = self._plan_type(_mission_type_field(msg), peer)
        if mission_type is None:
            return err
        state = self._slots[mission_type]
        if isinstance(state, Receiving) and state.peer != peer:
            event = TxEvent.BUSY
        elif count == 0:
            event = TxEvent.UPLOAD_EMPTY
        elif count > self.store.capacity:
            event = TxEvent.UPLOAD_TOO_BIG
        else:
            event = TxEvent.UPLOAD_COUNT
        return self._run(_Input(event, peer, mission_type, count=count), now)

    def _on_item(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        legacy = _msg_type(msg) == "MISSION_ITEM"
        mission_type, err = self._plan_type(_mission_type_field(msg), peer)
        if mission_type is None:
            return err
        parsed = _item_from_msg(msg, mission_type, legacy)
        if parsed is None:
            self.stats.malformed += 1
            return []
        item, result = parsed
        seq = item.seq
        state = self._slots[mission_type]
        if isinstance(state, Receiving):
            if state.peer != peer:
                event = TxEvent.ITEM_FOREIGN
            elif seq == state.next_seq:
                if result is not MissionResult.ACCEPTED:
                    event = TxEvent.ITEM_INVALID
                elif seq == state.count - 1:
                    event = TxEvent.ITEM_LAST
                else:
                    event = TxEvent.ITEM_NEXT
            elif self.flavour.out_of_sequence_nack or seq < state.count:
                event = TxEvent.ITEM_OUT_OF_SEQUENCE
            else:
                event, result = TxEvent.ITEM_BEYOND_COUNT, MissionResult.INVALID_SEQUENCE
        elif (
            isinstance(state, Idle)
            and state.completed is not None
            and state.completed.peer == peer
            and state.completed.last_seq == seq
        ):
            event = TxEvent.ITEM_REPEAT_LAST
        else:
            event = TxEvent.ITEM_UNSOLICITED
        inp = _Input(event, peer, mission_type, seq=seq, item=item, result=result, legacy=legacy)
        return self._run(inp, now)

    def _on_request_list(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        mission_type, err = self._plan_type(_mission_type_field(msg), peer)
        if mission_type is None:
            return err
        busy = isinstance(self._slots[mission_type], Receiving)
        event = TxEvent.BUSY if busy else TxEvent.DOWNLOAD_LIST
        return self._run(_Input(event, peer, mission_type), now)

    def _on_request(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        seq = _uint(msg, "seq", 16)
        if seq is None:
            self.stats.malformed += 1
            return []
        mission_type, err = self._plan_type(_mission_type_field(msg), peer)
        if mission_type is None:
            return err
        if isinstance(self._slots[mission_type], Receiving):
            # ArduPilot: "someone is uploading a mission; reject fetching of points".
            event = TxEvent.BUSY
        elif seq < self.download_count(mission_type):
            event = TxEvent.DOWNLOAD_ITEM
        else:
            event = TxEvent.DOWNLOAD_BAD_SEQ
        legacy = _msg_type(msg) == "MISSION_REQUEST"
        return self._run(_Input(event, peer, mission_type, seq=seq, legacy=legacy), now)

    def _on_ack(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        result = _uint(msg, "type", 8)
        raw_type = _mission_type_field(msg)
        if result is None or raw_type is None:
            self.stats.malformed += 1
            return []
        if raw_type not in PLAN_TYPES:
            # Never answer an ACK with an ACK: that is how two peers ping-pong forever.
            self.stats.stray += 1
            return []
        mission_type = MissionType(raw_type)
        state = self._slots[mission_type]
        ends_download = isinstance(state, Sending) and state.peer == peer
        cancels_upload = (
            isinstance(state, Receiving)
            and state.peer == peer
            and self.flavour.accepts_cancel
            and result != MissionResult.ACCEPTED
        )
        event = TxEvent.PEER_ACK if ends_download or cancels_upload else TxEvent.STRAY_ACK
        return self._run(_Input(event, peer, mission_type, result=_result(result)), now)

    def _on_clear_all(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        raw = _mission_type_field(msg)
        if raw == MissionType.ALL:
            types: tuple[MissionType, ...] = PLAN_TYPES
            ack_type = int(MissionType.ALL)
        else:
            mission_type, err = self._plan_type(raw, peer)
            if mission_type is None:
                return err
            types, ack_type = (mission_type,), int(mission_type)
        inputs = [_Input(self._classify_clear(t), peer, t, ack_type=ack_type) for t in types]
        # One MISSION_CLEAR_ALL gets one MISSION_ACK, so a clear of ALL is all-or-nothing: the
        # first slot that denies or refuses answers for the whole request.
        for inp in inputs:
            if inp.event is not TxEvent.CLEAR:
                return self._run(inp, now)
        for inp in inputs:
            self._run(inp, now)
        return [self._ack(peer, MissionResult.ACCEPTED, ack_type)]

    def _classify_clear(self, mission_type: MissionType) -> TxEvent:
        if isinstance(self._slots[mission_type], Receiving):
            return TxEvent.BUSY
        if (
            mission_type is MissionType.MISSION
            and self.flavour.refuse_clear_while_running
            and isinstance(self.host, MissionRunState)
            and self.host.mission_running()
        ):
            return TxEvent.CLEAR_REFUSED
        return TxEvent.CLEAR

    def _on_set_current(self, msg: Any, peer: PeerAddress, now: float) -> list[Outgoing]:
        # Not a transaction (no timeout, no ACK): the spec answers with a broadcast of the
        # result, "because the success/failure is relevant to all mission-handling clients".
        seq = _uint(msg, "seq", 16)
        if seq is None:
            self.stats.malformed += 1
            return []
        if self.host.set_current(seq):
            self.stats.set_current_ok += 1
            current = min(max(self.host.current_seq(), 0), UINT16_MAX)
            reply = mavlink2.MAVLink_mission_current_message(current, self.mission_total(), 0, 0)
            return [(reply, BROADCAST)]
        self.stats.set_current_failed += 1
        text = f"Mission seq {seq} is not a valid item".encode("ascii")
        return [(mavlink2.MAVLink_statustext_message(MAV_SEVERITY_WARNING, text), BROADCAST)]

    # --- actions: (state, input, slot, now) -> (new state or None to keep / go idle, output) --

    def _start_upload(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.uploads_started += 1
        # A restart by the same GCS keeps what we learnt about the message set it speaks.
        legacy = isinstance(state, Receiving) and state.peer == inp.peer and state.legacy
        new = Receiving(inp.peer, mt, inp.count, 0, now + self.item_timeout, 0, (), legacy)
        log.info("mission %s: upload of %d items from %s", mt.name, inp.count, inp.peer)
        return new, [self._request(new)]

    def _clear_by_upload(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        # The spec: "Uploading an empty mission (MISSION_COUNT is 0) has the same effect as
        # clearing the mission" (ArduPilot allows it even while the mission runs).
        self._empty_plan(mt)
        return Idle(), [self._ack(inp.peer, MissionResult.ACCEPTED, int(mt))]

    def _reject_count(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.uploads_rejected += 1
        log.info("mission %s: %d items do not fit in %d", mt.name, inp.count, self.store.capacity)
        return None, [self._ack(inp.peer, MissionResult.NO_SPACE, int(mt))]

    def _accept_item(self, state: Transaction, inp: _Input, now: float) -> _Step:
        assert isinstance(state, Receiving) and inp.item is not None
        new = replace(
            state,
            next_seq=state.next_seq + 1,
            deadline=now + self.item_timeout,
            retries=0,
            items=(*state.items, inp.item),
            legacy=inp.legacy,
        )
        return new, [self._request(new)]

    def _commit_upload(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        assert isinstance(state, Receiving) and inp.item is not None
        items = [*state.items, inp.item]
        # The one place a plan is replaced by an upload: only when every item has been accepted.
        self.store.replace(mt, items)
        self.host.on_plan_replaced(mt)
        self.stats.uploads_completed += 1
        log.info("mission %s: %d items accepted from %s", mt.name, len(items), inp.peer)
        done = Idle(CompletedUpload(inp.peer, inp.seq))
        return done, [self._ack(inp.peer, MissionResult.ACCEPTED, int(mt))]

    def _reject_item(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        # "Errors are considered unrecoverable": the upload ends, the stored plan is unaltered.
        self.stats.uploads_rejected += 1
        log.info("mission %s: item %d rejected (%s)", mt.name, inp.seq, inp.result.name)
        return None, [self._ack(inp.peer, inp.result, int(mt))]

    def _out_of_sequence(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        assert isinstance(state, Receiving)
        self.stats.out_of_sequence += 1
        if self.flavour.out_of_sequence_nack:
            # ArduPilot NACKs and waits; its re-request timer stays where it was.
            return None, [self._ack(inp.peer, MissionResult.INVALID_SEQUENCE, int(mt))]
        # The spec: "the expected item should be re-requested by the vehicle (the out-of-sequence
        # item is dropped)". Retries are not reset: only progress does that.
        new = replace(state, deadline=now + self.item_timeout, legacy=inp.legacy)
        return new, [self._request(new)]

    def _deny(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.denied += 1
        ack_type = int(mt) if inp.ack_type is None else inp.ack_type
        return None, [self._ack(inp.peer, MissionResult.DENIED, ack_type)]

    def _reack_last(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.reacks += 1
        return None, [self._ack(inp.peer, MissionResult.ACCEPTED, int(mt))]

    def _nack_unsolicited(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        # The spec lets a peer in the idle state "respond with an appropriate error for that
        # state"; ArduPilot answers an item outside an upload with MAV_MISSION_ERROR.
        self.stats.stray += 1
        return None, [self._ack(inp.peer, MissionResult.ERROR, int(mt))]

    def _send_count(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.downloads_started += 1
        count = self.download_count(mt)
        new = Sending(inp.peer, mt, count, now + self.download_timeout)
        msg = mavlink2.MAVLink_mission_count_message(
            inp.peer.sysid, inp.peer.compid, count, int(mt)
        )
        return new, [(msg, inp.peer.link)]

    def _send_item(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.items_sent += 1
        msg = self._item_message(mt, inp.seq, inp.peer, inp.legacy)
        if isinstance(state, Sending) and state.peer == inp.peer:
            return replace(state, deadline=now + self.download_timeout), [(msg, inp.peer.link)]
        return None, [(msg, inp.peer.link)]

    def _nack_seq(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.bad_requests += 1
        return None, [self._ack(inp.peer, MissionResult.INVALID_SEQUENCE, int(mt))]

    def _finish_download(self, state: Transaction, inp: _Input, now: float) -> _Step:
        self.stats.downloads_completed += 1
        return None, []

    def _cancel_upload(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        # The GCS's MISSION_ACK already told both ends to go idle; nothing to answer.
        self.stats.uploads_cancelled += 1
        log.info("mission %s: upload cancelled by %s (%s)", mt.name, inp.peer, inp.result.name)
        return None, []

    def _ignore(self, state: Transaction, inp: _Input, now: float) -> _Step:
        self.stats.stray += 1
        return None, []

    def _clear(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        # The MISSION_ACK is sent by _on_clear_all, once for all the types it clears.
        self._empty_plan(mt)
        return Idle(), []

    def _refuse_clear(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        self.stats.clears_refused += 1
        ack_type = int(mt) if inp.ack_type is None else inp.ack_type
        return None, [self._ack(inp.peer, MissionResult.ERROR, ack_type)]

    def _rerequest(self, state: Transaction, inp: _Input, now: float) -> _Step:
        assert isinstance(state, Receiving)
        self.stats.rerequests += 1
        new = replace(state, retries=state.retries + 1, deadline=now + self.item_timeout)
        return new, [self._request(new)]

    def _abandon_upload(self, state: Transaction, inp: _Input, now: float) -> _Step:
        mt = inp.mission_type
        # "If no response is received after a number of retries then the client must cancel the
        # operation and return to an idle state"; cancelling is an OPERATION_CANCELLED ack.
        assert isinstance(state, Receiving)
        self.stats.uploads_timed_out += 1
        log.info(
            "mission %s: upload from %s timed out waiting for item %d",
            mt.name,
            inp.peer,
            state.next_seq,
        )
        return None, [self._ack(inp.peer, MissionResult.OPERATION_CANCELLED, int(mt))]

    def _forget_download(self, state: Transaction, inp: _Input, now: float) -> _Step:
        self.stats.downloads_abandoned += 1
        return None, []

    # --- helpers ----------------------------------------------------------------------------

    def _empty_plan(self, mt: MissionType) -> None:
        self.store.clear(mt)
        self.host.on_plan_replaced(mt)
        self.stats.clears += 1

    def _ack(self, peer: PeerAddress, result: MissionResult, mission_type: int) -> Outgoing:
        msg = mavlink2.MAVLink_mission_ack_message(
            peer.sysid, peer.compid, int(result), mission_type
        )
        return msg, peer.link

    def _request(self, state: Receiving) -> Outgoing:
        cls = (
            mavlink2.MAVLink_mission_request_message
            if state.legacy
            else mavlink2.MAVLink_mission_request_int_message
        )
        msg = cls(state.peer.sysid, state.peer.compid, state.next_seq, int(state.mission_type))
        return msg, state.peer.link

    def _stored_item(self, mt: MissionType, seq: int) -> MissionItem:
        if self.flavour.item0_is_home and mt is MissionType.MISSION and seq == 0:
            # ArduPilot: "The first mission sequence number (seq==0) is populated with the home
            # position of the vehicle instead of the first mission item."
            return replace(self.host.home_item(), seq=0, mission_type=int(mt))
        return self.store.items(mt)[seq].with_seq(seq)

    def _item_message(self, mt: MissionType, seq: int, peer: PeerAddress, legacy: bool) -> Any:
        item = self._stored_item(mt, seq)
        # "current: When downloading, whether the item is the current mission item."
        current = int(mt is MissionType.MISSION and seq == self.host.current_seq())
        head = (peer.sysid, peer.compid, seq, item.frame, item.command, current, item.autocontinue)
        params = (item.param1, item.param2, item.param3, item.param4)
        if legacy and self.flavour.legacy_request_gets_legacy_item:
            x, y = _unscale_xy(item.x, item.frame), _unscale_xy(item.y, item.frame)
            return mavlink2.MAVLink_mission_item_message(*head, *params, x, y, item.z, int(mt))
        return mavlink2.MAVLink_mission_item_int_message(
            *head, *params, item.x, item.y, item.z, int(mt)
        )


def _result(value: int) -> MissionResult:
    try:
        return MissionResult(value)
    except ValueError:
        return MissionResult.ERROR
