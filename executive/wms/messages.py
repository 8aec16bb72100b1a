"""The WMS protocol's messages, version 1: strict pydantic models and their decoding.

Modelled on VDA 5050 (order / instantActions / state, each message carrying ``header_id``,
``timestamp`` and ``version``; orders idempotent on ``(order_id, order_update_id)``), in the
house's names (snake case, units in the names). Incoming messages (:class:`Order`,
:class:`InstantActions`) are parsed by :func:`decode`: the payload cap first, then UTF-8,
then JSON (``NaN`` and ``Infinity`` refused), then the model (unknown keys rejected, no type
coercion, finite numbers only); every problem becomes an :class:`ErrorEntry` with a typed
``error_type`` and the field's path. Outgoing messages (:class:`OrderAck`,
:class:`InstantActionsAck`, :class:`OrderState`, :class:`CellState`) are built by the service.
docs/wms.md describes them with examples; docs/wms-schemas/ holds their JSON Schemas
(:mod:`executive.wms.schemas`).
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from executive.config.messages import one_line

PROTOCOL_VERSION = "1.0.0"  # the version every message carries; the service accepts major 1
ENCODING = "application/json"
ID_PATTERN = r"^[A-Za-z0-9_.:\-]{1,64}$"  # order and action ids: key-expression safe
SKU_PATTERN = r"^[A-Za-z0-9_.:/#+\-]{1,64}$"
MAX_ID_NUMBER = 2**53 - 1  # header and update ids: exact in every JSON reader (IEEE doubles)

OrderStatus = Literal["WAITING", "RUNNING", "FINISHED", "FAILED", "CANCELED"]
TERMINAL_STATUSES: tuple[str, ...] = ("FINISHED", "FAILED", "CANCELED")
AckResult = Literal["ACCEPTED", "REJECTED", "DUPLICATE"]

ErrorType = Literal[
    # the message itself
    "payload_too_large",  # more bytes than the service's cap (wms.max_payload_bytes)
    "malformed_json",  # not UTF-8, not JSON
    "non_finite_number",  # NaN, Infinity or a number too large for a double
    "wrong_type",  # a value of the wrong JSON type (the field says which)
    "missing_field",  # a required field is absent
    "unknown_field",  # a field the message does not have
    "invalid_field",  # a value out of range or of the wrong form
    "unsupported_version",  # a version whose major is not 1
    # the order against the cell and the robot
    "unknown_destination",  # destination.bin_id is not this cell's id
    "too_heavy",  # item.mass_kg above robot.max_payload_kg
    "thickness_out_of_range",  # item.thickness_m outside robot.item_thickness_m
    "too_large_for_gripper",  # item.thickness_m wider than robot.gripper_opening_m
    "inconsistent_dimensions",  # not length_m >= width_m >= thickness_m
    "no_free_space",  # the item does not fit the bin beside its contents
    # the order against the service
    "robot_offline",  # the robot's driver is not online (order rejected, or the running one failed)
    "order_running",  # an update to the order that is running
    "order_ended",  # an update to an order that already ended
    "stale_update",  # an order_update_id below the one the service holds
    # the run
    "interrupted_by_restart",  # the service stopped (or was killed) while the order ran
    "interrupted_by_shutdown",  # the service was stopped while the order ran
    "scene_error",  # the simulator could not set the order's scene up
    "stow_failed",  # the tree ran to its end and the success check failed
    "canceled",  # an instant action canceled it
    "internal",  # the service failed unexpectedly (it logs the traceback and goes on)
    # instant actions
    "unknown_order",  # cancel_order of an order the service does not know
    "order_not_cancelable",  # cancel_order of an order that already ended
]
ERROR_TYPES: tuple[str, ...] = ErrorType.__args__  # type: ignore[attr-defined]

PositiveMetres = Annotated[float, Field(gt=0, le=2.0, allow_inf_nan=False)]
Identifier = Annotated[str, Field(pattern=ID_PATTERN)]
IdNumber = Annotated[int, Field(ge=0, le=MAX_ID_NUMBER)]


class WireModel(BaseModel):
    """Base of every message: unknown keys rejected, no type coercion, frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class Header(WireModel):
    """What every message carries first (VDA 5050's header)."""

    header_id: IdNumber  # rises by one per message of that kind from one sender
    timestamp: str  # ISO 8601 with a time zone, e.g. 2026-12-20T10:00:00Z
    version: Annotated[str, Field(pattern=r"^\d+\.\d+\.\d+$")]  # the protocol version, 1.0.0

    @field_validator("timestamp")
    @classmethod
    def _iso_timestamp(cls, value: str) -> str:
        try:
            parsed = datetime.fromisoformat(value)
        except ValueError:
            raise ValueError("must be an ISO 8601 date and time, e.g. 2026-12-20T10:00:00Z") from None
        if parsed.tzinfo is None:
            raise ValueError("must carry a time zone (Z or +hh:mm)")
        return value


class ErrorEntry(WireModel):
    """One problem (VDA 5050's error: type, description, hint, references)."""

    error_type: ErrorType
    description: str
    field: str | None = None  # the field's path, e.g. ``item.mass_kg``
    hint: str | None = None  # what to change


class Sku(WireModel):
    """An object as a warehouse's inventory knows it (a box: length >= width >= thickness)."""

    sku: Annotated[str, Field(pattern=SKU_PATTERN)]
    length_m: PositiveMetres  # longest side, m (upright in the bin once stowed)
    width_m: PositiveMetres  # middle side, m (into the bin once stowed)
    thickness_m: PositiveMetres  # shortest side, m (across the bin once stowed; the grasp closes on it)
    mass_kg: Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)]


class Destination(WireModel):
    """Where the item goes: the bin (the cell's shelf; its id is the cell id)."""

    bin_id: Identifier


class Order(Header):
    """A stow order: put ``item`` into the bin ``destination``."""

    order_id: Identifier
    order_update_id: IdNumber  # a bigger one replaces a waiting order; the same one is a duplicate
    priority: Annotated[int, Field(ge=0, le=9)]  # higher runs first; FIFO within a priority
    item: Sku
    destination: Destination
    # What stands in the bin, nearest its lean wall first (2-4 objects); None: unknown (the
    # cell's own draw in simulation).
    bin_contents: Annotated[list[Sku], Field(min_length=2, max_length=4)] | None = None


ActionType = Literal["cancel_order", "pause", "resume", "state_request"]


class InstantAction(WireModel):
    """One instant action: ``cancel_order`` (needs ``order_id``), ``pause`` / ``resume`` the
    queue, ``state_request`` (the state is published again)."""

    action_id: Identifier
    action_type: ActionType
    order_id: Identifier | None = None


class InstantActions(Header):
    """Instant actions, run in order, each answered in :class:`InstantActionsAck`."""

    actions: Annotated[list[InstantAction], Field(min_length=1, max_length=16)]


class OrderAck(Header):
    """The answer to an order: ACCEPTED (journaled, queued), REJECTED (with errors) or
    DUPLICATE (this order id and update id were accepted before: nothing changed)."""

    cell_id: str
    order_id: str | None  # None where the message was too broken to read it
    order_update_id: int | None
    result: AckResult
    status: OrderStatus | None = None  # the order's status now (ACCEPTED, DUPLICATE)
    errors: list[ErrorEntry] = []


class ActionResult(WireModel):
    """The outcome of one instant action."""

    action_id: str | None
    action_type: str | None
    result: Literal["FINISHED", "FAILED"]
    errors: list[ErrorEntry] = []


class InstantActionsAck(Header):
    """The answer to instant actions: one result per action (or message errors)."""

    cell_id: str
    results: list[ActionResult] = []
    errors: list[ErrorEntry] = []  # why the message as a whole was refused


class OrderState(Header):
    """One order's state (published on every change; answered to a query by its id)."""

    cell_id: str
    order_id: str
    order_update_id: int
    priority: int
    sku: str
    status: OrderStatus
    step: str | None = None  # RUNNING: the current step, e.g. ``executing sweep``
    attempts: int = 0  # how many times it started running
    requeued: int = 0  # how many times a restart queued it again (wms.interrupted_retries)
    errors: list[ErrorEntry] = []  # FAILED, CANCELED: why
    report: dict[str, Any] | None = None  # FINISHED, FAILED after a run: the run report
    accepted_at: str | None = None
    started_at: str | None = None
    ended_at: str | None = None


class WaitingOrder(WireModel):
    """An order in the queue."""

    order_id: str
    order_update_id: int
    priority: int


class RunningOrder(WireModel):
    """The order that is running."""

    order_id: str
    order_update_id: int
    step: str | None


class CellState(Header):
    """The cell's state (published on every change and every heartbeat)."""

    cell_id: str
    sequence: int  # rises by one per publication: a stuck service is seen by a stuck sequence
    paused: bool  # the queue is paused (the running order, if any, goes on)
    robot_online: bool
    running: RunningOrder | None
    waiting: list[WaitingOrder]  # the first 100 in the order they will run
    waiting_count: int  # all waiting orders
    finished_count: int
    failed_count: int
    canceled_count: int


M = TypeVar("M", bound=BaseModel)


class MessageRejected(Exception):
    """A message that cannot be read; ``errors`` says why (one entry per problem)."""

    def __init__(self, errors: list[ErrorEntry]):
        super().__init__("; ".join(f"{e.field + ': ' if e.field else ''}{e.description}" for e in errors))
        self.errors = errors


def now_timestamp() -> str:
    """The current time as the messages carry it (UTC, milliseconds, ``Z``)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _refuse_constant(name: str) -> float:
    raise _NonFinite(name)


class _NonFinite(ValueError):
    pass


def _shown(value: Any) -> str:
    text = repr(value)
    return one_line(text if len(text) <= 60 else text[:57] + "...")


def _error_of(detail: dict[str, Any]) -> ErrorEntry:
    location = ".".join(str(part) for part in detail["loc"])
    kind = detail["type"]
    message = detail["msg"].removeprefix("Value error, ")
    if kind == "missing":
        return ErrorEntry(error_type="missing_field", field=location, description="required field is missing")
    if kind == "extra_forbidden":
        return ErrorEntry(error_type="unknown_field", field=location, description="unknown field")
    shown = f" (got {_shown(detail.get('input'))})"
    if kind == "finite_number":
        return ErrorEntry(error_type="non_finite_number", field=location, description=message + shown)
    if kind.endswith("_type") or kind in ("model_type", "dict_type", "list_type"):
        return ErrorEntry(error_type="wrong_type", field=location, description=one_line(message) + shown)
    return ErrorEntry(error_type="invalid_field", field=location, description=one_line(message) + shown)


def _contains_non_finite(value: Any, depth: int = 0) -> bool:
    # json.loads turns 1e999 into inf; a string field never holds a float.
    if isinstance(value, float):
        return not math.isfinite(value)
    if depth > 64:
        return False
    if isinstance(value, dict):
        return any(_contains_non_finite(item, depth + 1) for item in value.values())
    if isinstance(value, list):
        return any(_contains_non_finite(item, depth + 1) for item in value)
    return False


def decode(model: type[M], payload: bytes, *, max_bytes: int) -> M:
    """Parses one incoming message.

    Args:
        model: :class:`Order` or :class:`InstantActions`.
        payload: The zenoh payload as it arrived.
        max_bytes: The cap (``wms.max_payload_bytes``); a larger payload is not parsed.

    Raises:
        MessageRejected: With one :class:`ErrorEntry` per problem.
    """
    if len(payload) > max_bytes:
        raise MessageRejected(
            [
                ErrorEntry(
                    error_type="payload_too_large",
                    description=f"{len(payload)} bytes, more than the cap of {max_bytes} bytes",
                )
            ]
        )
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as error:
        raise MessageRejected(
            [ErrorEntry(error_type="malformed_json", description=f"not UTF-8 text (byte {error.start})")]
        ) from None
    try:
        data = json.loads(text, parse_constant=_refuse_constant)
    except _NonFinite as error:
        raise MessageRejected(
            [ErrorEntry(error_type="non_finite_number", description=f"{error} is not a JSON number")]
        ) from None
    except (ValueError, RecursionError) as error:  # JSONDecodeError, a 5000-digit integer
        raise MessageRejected(
            [ErrorEntry(error_type="malformed_json", description=one_line(f"not JSON: {error}")[:200])]
        ) from None
    if not isinstance(data, dict):
        raise MessageRejected(
            [
                ErrorEntry(
                    error_type="wrong_type", description=f"expected a JSON object, got {type(data).__name__}"
                )
            ]
        )
    version = data.get("version")
    if isinstance(version, str) and not version.startswith(PROTOCOL_VERSION.split(".")[0] + "."):
        raise MessageRejected(
            [
                ErrorEntry(
                    error_type="unsupported_version",
                    field="version",
                    description=f"this service speaks version {PROTOCOL_VERSION} (got {_shown(version)})",
                )
            ]
        )
    if _contains_non_finite(data):
        raise MessageRejected(
            [ErrorEntry(error_type="non_finite_number", description="a number too large for a double")]
        )
    try:
        return model.model_validate(data)
    except ValidationError as error:
        entries = [_error_of(detail) for detail in error.errors(include_url=False)]
        raise MessageRejected(entries[:20]) from None


def encode(message: BaseModel) -> bytes:
    """A message as its UTF-8 JSON payload."""
    return message.model_dump_json().encode("utf-8")


def peek_ids(payload: bytes, max_bytes: int) -> tuple[str | None, int | None]:
    """``(order_id, order_update_id)`` of an order that failed to parse, where they can be read
    (for the REJECTED answer); None for each that cannot."""
    if len(payload) > max_bytes:
        return None, None
    try:
        data = json.loads(payload.decode("utf-8"), parse_constant=_refuse_constant)
    except (ValueError, RecursionError):
        return None, None
    if not isinstance(data, dict):
        return None, None
    order_id = data.get("order_id")
    update_id = data.get("order_update_id")
    order_id = order_id if isinstance(order_id, str) and len(order_id) <= 64 else None
    update_id = update_id if type(update_id) is int and 0 <= update_id <= MAX_ID_NUMBER else None
    return order_id, update_id
