"""Fixed-size IDL structs: C-struct memory image and XCDR1 (plain CDR) encoding.

An IDL struct is described once, as a tuple of :class:`Member` on a dataclass
(``__idl__``). From that one description :func:`layout_of` derives

* the **C image**: members at natural C alignment (each primitive aligned to its size,
  a nested struct to its largest member, every struct padded to a multiple of its
  alignment), padding bytes zero. This is what the Unitree SDK computes its CRC over.
* the **CDR payload** (XCDR1, little endian, *after* the 4-byte encapsulation
  header): every primitive aligned to ``min(size, 8)`` relative to the first payload
  byte, nested structs and arrays add no alignment of their own and no trailing
  padding, padding bytes zero.

Both are fixed-size for these types (no strings, no sequences), so each is one
precompiled :class:`struct.Struct` whose values come in the same order: the leaves of
the struct tree, depth first. An octet array is one leaf (a ``bytes`` value); any other
array contributes one value per element.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, fields, is_dataclass
from typing import Any, ClassVar, Protocol

from firmware_bridge.codecs.errors import InvalidField

__all__ = [
    "CDR_LE_HEADER",
    "FLOAT32",
    "FLOAT32_MAX",
    "INT8",
    "INT16",
    "INT32",
    "UINT8",
    "UINT16",
    "UINT32",
    "IdlStruct",
    "Layout",
    "Leaf",
    "Member",
    "Node",
    "Prim",
    "build_unchecked",
    "check_float",
    "check_int",
    "layout_of",
    "validate_struct",
]

#: XCDR1 encapsulation header: representation id CDR_LE (0x0001), options 0x0000.
CDR_LE_HEADER = b"\x00\x01\x00\x00"


@dataclass(frozen=True, slots=True)
class Prim:
    """An IDL primitive type.

    Attributes:
        idl: IDL spelling (``octet``, ``uint16``, ...).
        code: :mod:`struct` format code (little-endian standard sizes).
        size: size [bytes]; also its alignment in C and in CDR.
    """

    idl: str
    code: str
    size: int


UINT8 = Prim("octet", "B", 1)
INT8 = Prim("int8", "b", 1)
UINT16 = Prim("uint16", "H", 2)
INT16 = Prim("int16", "h", 2)
UINT32 = Prim("uint32", "I", 4)
INT32 = Prim("int32", "i", 4)
FLOAT32 = Prim("float", "f", 4)


class IdlStruct(Protocol):
    """A frozen, slotted dataclass carrying its IDL description.

    ``__idl__`` lists the members in IDL order (same names and order as the dataclass
    fields); the optional ``__idl_finite__`` names float members that must be finite.
    """

    __idl__: ClassVar[tuple[Member, ...]]


@dataclass(frozen=True, slots=True)
class Member:
    """One member of an IDL struct.

    Attributes:
        name: member name (equal to the dataclass field name, same order).
        type: a :class:`Prim` or a nested IDL dataclass.
        count: ``None`` for a scalar, ``n`` for a fixed array ``T name[n]``.
    """

    name: str
    type: Prim | type
    count: int | None = None


@dataclass(frozen=True, slots=True)
class Leaf:
    """One value slot of the flat value tuple.

    Attributes:
        path: dotted path, e.g. ``motor_cmd[3].q`` or ``wireless_remote``.
        prim: primitive type.
        count: number of elements (1 for a scalar).
        as_bytes: octet array carried as a single ``bytes`` value.
        c_offset: offset in the C image [bytes].
        cdr_offset: offset in the CDR payload, after the 4-byte header [bytes].
        finite: float member that must be finite (listed in its class's
            ``__idl_finite__``).
    """

    path: str
    prim: Prim
    count: int
    as_bytes: bool
    c_offset: int
    cdr_offset: int
    finite: bool = False

    @property
    def n_values(self) -> int:
        """Number of entries this leaf occupies in the flat value tuple."""
        return 1 if self.as_bytes or self.count == 1 else self.count

    @property
    def size(self) -> int:
        """Size [bytes] (identical in C and in CDR)."""
        return self.prim.size * self.count


@dataclass(frozen=True, slots=True)
class Node:
    """Any member (scalar, array or nested struct) with its place in both encodings.

    Attributes:
        path: dotted path.
        idl_type: IDL type spelling, e.g. ``float[4]`` or ``MotorCmd_[20]``.
        c_offset, c_size: place in the C image [bytes].
        cdr_offset, cdr_size: place in the CDR payload [bytes].
    """

    path: str
    idl_type: str
    c_offset: int
    c_size: int
    cdr_offset: int
    cdr_size: int


def _roundup(x: int, a: int) -> int:
    return (x + a - 1) // a * a


_MEMBERS: dict[type, tuple[Member, ...]] = {}


def _members(cls: type) -> tuple[Member, ...]:
    """``cls.__idl__``, checked once against the dataclass fields."""
    cached = _MEMBERS.get(cls)
    if cached is not None:
        return cached
    members: tuple[Member, ...] | None = getattr(cls, "__idl__", None)
    if members is None or not is_dataclass(cls):
        raise TypeError(f"{cls!r} is not an IDL dataclass (no __idl__)")
    names = tuple(f.name for f in fields(cls))
    if names != tuple(m.name for m in members):
        raise TypeError(f"{cls.__name__}: dataclass fields {names} differ from __idl__")
    _MEMBERS[cls] = members
    return members


def _finite_names(cls: type) -> frozenset[str]:
    names: frozenset[str] = getattr(cls, "__idl_finite__", frozenset())
    return names


def _c_size_align(cls: type) -> tuple[int, int]:
    """(sizeof, alignof) of the C struct equivalent to ``cls``."""
    offset, align = 0, 1
    for m in _members(cls):
        n = 1 if m.count is None else m.count
        if isinstance(m.type, Prim):
            a, size = m.type.size, m.type.size * n
        else:
            sub_size, a = _c_size_align(m.type)
            size = sub_size * n
        offset = _roundup(offset, a) + size
        align = max(align, a)
    return _roundup(offset, align), align


def _type_name(m: Member) -> str:
    base = m.type.idl if isinstance(m.type, Prim) else m.type.__name__
    return base if m.count is None else f"{base}[{m.count}]"


class _Walker:
    """Depth-first walk of a struct tree placing every member in both encodings."""

    def __init__(self) -> None:
        self.leaves: list[Leaf] = []
        self.nodes: list[Node] = []
        self.cdr_pos = 0

    def struct(self, cls: type, prefix: str, c_base: int) -> None:
        offset = 0
        for m in _members(cls):
            path = f"{prefix}{m.name}"
            n = 1 if m.count is None else m.count
            if isinstance(m.type, Prim):
                offset = _roundup(offset, m.type.size)
                self.cdr_pos = _roundup(self.cdr_pos, min(m.type.size, 8))
                leaf = Leaf(
                    path=path,
                    prim=m.type,
                    count=n,
                    as_bytes=m.type is UINT8 and m.count is not None,
                    c_offset=c_base + offset,
                    cdr_offset=self.cdr_pos,
                    finite=m.name in _finite_names(cls),
                )
                self.leaves.append(leaf)
                self.nodes.append(
                    Node(path, _type_name(m), leaf.c_offset, leaf.size, leaf.cdr_offset, leaf.size)
                )
                offset += leaf.size
                self.cdr_pos += leaf.size
            else:
                sub_size, sub_align = _c_size_align(m.type)
                offset = _roundup(offset, sub_align)
                node_index = len(self.nodes)
                self.nodes.append(Node(path, _type_name(m), 0, 0, 0, 0))  # filled below
                cdr_start = self.cdr_pos
                for i in range(n):
                    sub = f"{path}[{i}]." if m.count is not None else f"{path}."
                    self.struct(m.type, sub, c_base + offset + i * sub_size)
                self.nodes[node_index] = Node(
                    path,
                    _type_name(m),
                    c_base + offset,
                    sub_size * n,
                    cdr_start,
                    self.cdr_pos - cdr_start,
                )
                offset += sub_size * n


def _format(leaves: list[Leaf], size: int, key: Callable[[Leaf], int]) -> str:
    """Little-endian struct format with explicit zero padding ('x')."""
    parts = ["<"]
    pos = 0
    for leaf in leaves:
        start = key(leaf)
        if start < pos:
            raise AssertionError(f"overlapping leaf {leaf.path}")
        if start > pos:
            parts.append(f"{start - pos}x")
        if leaf.as_bytes:
            parts.append(f"{leaf.count}s")
        else:
            parts.append(f"{leaf.count}{leaf.prim.code}" if leaf.count > 1 else leaf.prim.code)
        pos = start + leaf.size
    if size > pos:
        parts.append(f"{size - pos}x")
    return "".join(parts)


@dataclass(frozen=True, slots=True)
class Layout:
    """Both byte layouts of one fixed-size IDL struct.

    Attributes:
        root: the IDL dataclass.
        leaves: value slots, depth first (the order of the flat value tuple).
        nodes: every member at every depth, depth first, for documentation and tests.
        c_size: ``sizeof`` of the C struct [bytes] (natural alignment, tail padding).
        c_align: ``alignof`` of the C struct [bytes].
        cdr_size: size of the CDR payload after the encapsulation header [bytes].
        c_struct: packs/unpacks the C image from/to the flat value tuple.
        cdr_struct: packs/unpacks the CDR payload from/to the flat value tuple.
        finite_indices: positions in the flat value tuple that must be finite floats.
    """

    root: type
    leaves: tuple[Leaf, ...]
    nodes: tuple[Node, ...]
    c_size: int
    c_align: int
    cdr_size: int
    c_struct: struct.Struct
    cdr_struct: struct.Struct
    finite_indices: tuple[int, ...]

    def node(self, path: str) -> Node:
        """The member at ``path`` (e.g. ``"motor_cmd[0].q"``, ``"bms_cmd"``)."""
        for node in self.nodes:
            if node.path == path:
                return node
        raise KeyError(path)

    @property
    def n_values(self) -> int:
        """Length of the flat value tuple."""
        return sum(leaf.n_values for leaf in self.leaves)

    # -- value tuple <-> dataclass ---------------------------------------------------

    def flatten(self, msg: Any) -> list[Any]:
        """Flat value list of ``msg`` (leaf order), ready for ``c_struct``/``cdr_struct``."""
        out: list[Any] = []
        _flatten(type(msg), msg, out)
        return out

    def build(self, values: tuple[Any, ...]) -> Any:
        """Instance of ``root`` from a flat value tuple (inverse of :meth:`flatten`).

        Trusted path for decoders: ``values`` must come from ``c_struct``/``cdr_struct``
        ``unpack`` (types and ranges guaranteed), so ``__post_init__`` validation is
        skipped; finiteness is checked here (``finite_indices``).

        Raises:
            InvalidField: a value at ``finite_indices`` is NaN or infinite.
        """
        self.check_finite(values)
        obj, end = _build(self.root, values, 0)
        if end != len(values):
            raise AssertionError(f"{self.root.__name__}: {len(values) - end} values left over")
        return obj

    def check_finite(self, values: tuple[Any, ...]) -> None:
        """The finiteness check of :meth:`build` alone (for decoders that build no message).

        Raises:
            InvalidField: a value at ``finite_indices`` is NaN or infinite.
        """
        if self.finite_indices:
            if not all(map(math.isfinite, map(values.__getitem__, self.finite_indices))):
                bad = next(i for i in self.finite_indices if not math.isfinite(values[i]))
                where = f"{self.root.__name__}: {self._value_path(bad)}"
                raise InvalidField(f"{where} is {values[bad]}")

    def value_index(self, path: str) -> int:
        """Position of leaf ``path`` (its first element) in the flat value tuple."""
        pos = 0
        for leaf in self.leaves:
            if leaf.path == path:
                return pos
            pos += leaf.n_values
        raise KeyError(path)

    def _value_path(self, index: int) -> str:
        pos = 0
        for leaf in self.leaves:
            if pos <= index < pos + leaf.n_values:
                return leaf.path if leaf.n_values == 1 else f"{leaf.path}[{index - pos}]"
            pos += leaf.n_values
        raise IndexError(index)


def _flatten(cls: type, msg: Any, out: list[Any]) -> None:
    for m in _members(cls):
        v = getattr(msg, m.name)
        if isinstance(m.type, Prim):
            if m.count is None or m.type is UINT8:
                out.append(v)
            else:
                out.extend(v)
        elif m.count is None:
            _flatten(m.type, v, out)
        else:
            for item in v:
                _flatten(m.type, item, out)


# Build plan per class: (setter, kind, count, nested class). kind 0: one value,
# 1: ``count`` values as a tuple, 2: one nested struct, 3: ``count`` nested structs.
_Plan = tuple[tuple[Callable[[Any, Any], None], int, int, type | None], ...]
_PLANS: dict[type, _Plan] = {}


def _plan(cls: type) -> _Plan:
    plan = _PLANS.get(cls)
    if plan is None:
        steps: list[tuple[Callable[[Any, Any], None], int, int, type | None]] = []
        for m in _members(cls):
            descriptor: Any = cls.__dict__.get(m.name)
            if not hasattr(descriptor, "__set__"):
                raise TypeError(f"{cls.__name__} must be a slotted dataclass (slots=True)")
            setter = descriptor.__set__
            if isinstance(m.type, Prim):
                kind = 0 if m.count is None or m.type is UINT8 else 1
                steps.append((setter, kind, m.count or 1, None))
            else:
                steps.append((setter, 2 if m.count is None else 3, m.count or 1, m.type))
        plan = _PLANS[cls] = tuple(steps)
    return plan


def build_unchecked(cls: type, values: tuple[Any, ...]) -> Any:
    """Instance of IDL dataclass ``cls`` from its flat values, skipping validation.

    Only for values already validated (by :func:`check_int` / :func:`check_float`) or
    produced by ``struct.unpack`` of the layout; anything else breaks the invariants.
    """
    obj, end = _build(cls, values, 0)
    if end != len(values):
        raise AssertionError(f"{cls.__name__}: {len(values) - end} values left over")
    return obj


def _build(cls: type, values: tuple[Any, ...], pos: int) -> tuple[Any, int]:
    """Instance of ``cls`` from ``values[pos:]`` without ``__post_init__`` (trusted)."""
    obj: Any = object.__new__(cls)
    for setter, kind, count, sub in _plan(cls):
        if kind == 0:
            setter(obj, values[pos])
            pos += 1
        elif kind == 1:
            setter(obj, values[pos : pos + count])
            pos += count
        elif kind == 2:
            item, pos = _build(sub, values, pos)  # type: ignore[arg-type]
            setter(obj, item)
        else:
            items = []
            for _ in range(count):
                item, pos = _build(sub, values, pos)  # type: ignore[arg-type]
                items.append(item)
            setter(obj, tuple(items))
    return obj, pos


_LAYOUTS: dict[type, Layout] = {}


def layout_of(cls: type) -> Layout:
    """The (cached) :class:`Layout` of an IDL dataclass."""
    cached = _LAYOUTS.get(cls)
    if cached is not None:
        return cached
    c_size, c_align = _c_size_align(cls)
    walker = _Walker()
    walker.struct(cls, "", 0)
    leaves = walker.leaves
    cdr_size = walker.cdr_pos
    finite_indices: list[int] = []
    pos = 0
    for leaf in leaves:
        if leaf.finite:
            finite_indices.extend(range(pos, pos + leaf.n_values))
        pos += leaf.n_values
    layout = Layout(
        root=cls,
        leaves=tuple(leaves),
        nodes=tuple(walker.nodes),
        c_size=c_size,
        c_align=c_align,
        cdr_size=cdr_size,
        c_struct=struct.Struct(_format(leaves, c_size, lambda leaf: leaf.c_offset)),
        cdr_struct=struct.Struct(_format(leaves, cdr_size, lambda leaf: leaf.cdr_offset)),
        finite_indices=tuple(finite_indices),
    )
    if layout.c_struct.size != c_size or layout.cdr_struct.size != cdr_size:
        raise AssertionError(f"{cls.__name__}: struct format size disagrees with layout")
    _LAYOUTS[cls] = layout
    return layout


# -- field validation used by the IDL dataclasses ------------------------------------------

_INT_RANGES = {
    UINT8: (0, 0xFF),
    INT8: (-0x80, 0x7F),
    UINT16: (0, 0xFFFF),
    INT16: (-0x8000, 0x7FFF),
    UINT32: (0, 0xFFFFFFFF),
    INT32: (-0x80000000, 0x7FFFFFFF),
}
#: Largest finite float32 [same units as the value checked].
FLOAT32_MAX = 3.4028234663852886e38


def check_int(owner: str, name: str, value: Any, prim: Prim) -> int:
    """``value`` as an int within the range of ``prim``; :class:`InvalidField` otherwise.

    Accepts ``int`` and anything with ``__index__`` (numpy integers); rejects floats,
    so nothing is silently truncated.
    """
    lo, hi = _INT_RANGES[prim]
    if type(value) is int:
        v = value
    else:
        try:
            v = value.__index__()
        except AttributeError:
            raise InvalidField(f"{owner}.{name}: expected an integer, got {value!r}") from None
    if not lo <= v <= hi:
        raise InvalidField(f"{owner}.{name}={v} outside {prim.idl} range [{lo}, {hi}]")
    return v


def check_float(owner: str, name: str, value: Any, finite: bool) -> float:
    """``value`` as a float that fits a float32 (and is finite if ``finite``).

    Accepts real numbers (``int``, ``float``, numpy scalars); rejects strings.
    """
    if type(value) is float:
        v = value
    elif isinstance(value, (str, bytes, bytearray)):
        raise InvalidField(f"{owner}.{name}: expected a float, got {value!r}")
    else:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InvalidField(f"{owner}.{name}: expected a float, got {value!r}") from None
    if -FLOAT32_MAX <= v <= FLOAT32_MAX:
        return v
    if v != v or v in (math.inf, -math.inf):
        if finite:
            raise InvalidField(f"{owner}.{name}={v} is not finite")
        return v
    raise InvalidField(f"{owner}.{name}={v} overflows float32")


# Validation plan per class: (name, kind, prim, count, finite, nested class) with kind
# 0 int scalar, 1 float scalar, 2 octet array, 3 int array, 4 float array, 5 struct,
# 6 struct array.
_Check = tuple[str, int, Prim | None, int, bool, type | None]
_CHECKS: dict[type, tuple[_Check, ...]] = {}


def _checks(cls: type) -> tuple[_Check, ...]:
    plan = _CHECKS.get(cls)
    if plan is None:
        finite = _finite_names(cls)
        steps: list[_Check] = []
        for m in _members(cls):
            n = m.count or 1
            if isinstance(m.type, Prim):
                is_float = m.type is FLOAT32
                if m.count is None:
                    kind = 1 if is_float else 0
                elif m.type is UINT8:
                    kind = 2
                else:
                    kind = 4 if is_float else 3
                steps.append((m.name, kind, m.type, n, m.name in finite, None))
            else:
                steps.append((m.name, 5 if m.count is None else 6, None, n, False, m.type))
        plan = _CHECKS[cls] = tuple(steps)
    return plan


def _as_tuple(owner: str, name: str, value: Any, count: int) -> tuple[Any, ...]:
    if type(value) is tuple:
        items = value
    else:
        if isinstance(value, (str, bytes, bytearray)):
            raise InvalidField(f"{owner}.{name}: expected an array, got {value!r}")
        try:
            items = tuple(value)
        except TypeError:
            raise InvalidField(f"{owner}.{name}: expected an array, got {value!r}") from None
    if len(items) != count:
        raise InvalidField(f"{owner}.{name}: {len(items)} elements, expected {count}")
    return items


def validate_struct(obj: Any) -> None:
    """Check and normalise every member of a frozen IDL dataclass instance in place.

    Scalars become ``int``/``float``; octet arrays become ``bytes``; other arrays become
    tuples; nested members must already be instances of their IDL dataclass.

    Args:
        obj: the instance (called from ``__post_init__``); float members named in its
            class's ``__idl_finite__`` must be finite.

    Raises:
        InvalidField: wrong type, wrong array length or out-of-range value.
    """
    cls = type(obj)
    owner = cls.__name__
    for name, kind, prim, count, finite, sub in _checks(cls):
        value = getattr(obj, name)
        new: Any
        if kind == 0:
            new = check_int(owner, name, value, prim)  # type: ignore[arg-type]
        elif kind == 1:
            new = check_float(owner, name, value, finite)
        elif kind == 2:
            if type(value) is bytes:
                new = value
            elif isinstance(value, str):
                raise InvalidField(f"{owner}.{name}: expected {count} octets, got {value!r}")
            else:
                try:
                    new = bytes(value)
                except (TypeError, ValueError):
                    raise InvalidField(
                        f"{owner}.{name}: expected {count} octets, got {value!r}"
                    ) from None
            if len(new) != count:
                raise InvalidField(f"{owner}.{name}: {len(new)} octets, expected {count}")
        elif kind == 3:
            items = _as_tuple(owner, name, value, count)
            new = tuple(check_int(owner, name, v, prim) for v in items)  # type: ignore[arg-type]
        elif kind == 4:
            items = _as_tuple(owner, name, value, count)
            new = tuple(check_float(owner, name, v, finite) for v in items)
        elif kind == 5:
            if type(value) is not sub:
                raise InvalidField(f"{owner}.{name}: expected {_name(sub)}, got {value!r}")
            new = value
        else:
            new = _as_tuple(owner, name, value, count)
            if not all(type(v) is sub for v in new):
                raise InvalidField(f"{owner}.{name}: expected {count} {_name(sub)}")
        if new is not value:
            object.__setattr__(obj, name, new)


def _name(cls: type | None) -> str:
    return "?" if cls is None else cls.__name__
