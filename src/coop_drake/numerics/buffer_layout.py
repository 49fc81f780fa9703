"""Flat buffers described once: named fields with (possibly symbolic) shapes, in order.

The compiled kernels return one flat float64 buffer each (returning one array instead
of twenty saves more than the kernels cost), and read parts of it as arrays of the
right shape. A :class:`BufferLayout` is the single description of such a buffer,
from which everything that needs the layout is derived:

* sizes, offsets and slices for given dimensions (:meth:`BufferLayout.size`,
  :meth:`BufferLayout.slices`, :meth:`BufferLayout.span` …);
* numpy views of a buffer, one per field, as a named tuple
  (:meth:`BufferLayout.views`, type :attr:`BufferLayout.views_type`);
* a numba function ``views(buf, *dims)`` returning the same named tuple of views
  (:attr:`BufferLayout.numba_views`), for the kernels. Its source text
  (:attr:`BufferLayout.numba_views_source`) is generated from the description and
  ``exec``'d, then wrapped with ``numba.njit``; a kernel that calls it compiles it
  into its own machine code (no call at run time);
* one name per entry (:meth:`BufferLayout.component_names`, e.g. for Drake's
  ``namedview``).

Example::

    >>> POSE = BufferLayout("pose", [("R", ("k", 3, 3)), ("p", ("k", 3)), ("G", (6, "6*k"))])
    >>> POSE.size(k=2)
    96
    >>> POSE.slices(k=2)["p"]
    slice(18, 24, None)
    >>> POSE.views(np.zeros(96), k=2).G.shape
    (6, 12)

and in a numba kernel, with ``pose_views = POSE.numba_views`` at module level::

    pose = pose_views(buf, k)
    R, G = pose.R, pose.G  # resolved at compile time

(the named tuple costs nothing; each view, like any numpy slice in numba, costs a
reference count update: a kernel that reads a few entries of a layout without
dimensions can use the constant :meth:`BufferLayout.offsets_tuple` instead).

Numba's cache and layouts. A kernel compiled with ``cache=True`` stores its machine
code, with the views function's offsets inside it, in numba's cache folder
(``__pycache__`` beside the kernel's source file by default; the package's own kernels
go to a per-user folder named after a digest of every kernel source,
:mod:`coop_drake.numerics.kernel_cache`, so an edited layout there never meets an old
cache), and numba re-uses it for as long as THAT file is unchanged
(numba 0.68 compares a hash of its contents; older versions its modification time and
size, so touching it is not enough): editing a layout description in another file
does not make the cache stale. After editing a layout, delete the
``__pycache__/<module>.*.nbi`` and ``*.nbc`` files of every module whose kernels read
it (or edit those modules). :meth:`BufferLayout.fingerprint` detects a forgotten
clear: compile it as a constant into a cached function of the kernel's module and
compare that with the description's fingerprint at import (as
:mod:`coop_drake.law.compiled_law` does; tests/test_buffer_layout.py shows both).

Imports numpy and numba only.
"""

from __future__ import annotations

import builtins
import collections
import keyword
import math
import operator
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numba
import numpy as np

from coop_drake.numerics.array_types import FloatArray

__all__ = ["BufferLayout"]

_RESERVED = ("buf",)  # the buffer argument of the generated numba function


#: A shape entry as its factors (ints and dimension names); a field's shape as its entries.
_Factors = tuple[int | str, ...]
_Shape = tuple[_Factors, ...]


class BufferLayout:
    """One flat buffer as consecutive named fields of given shapes, each row-major.

    Args:
        name: what the buffer holds (an identifier; in error messages and in the
            generated function's name).
        fields: ``(name, shape)`` or ``(name, shape, description)`` per field, in
            buffer order. ``shape`` is a non-empty tuple whose entries are
            non-negative ints, dimension names (identifiers such as ``"k"``,
            ``"m"``, ``"s_r"``, not starting with ``_``) or products of those
            written ``"6*k"``; dimension values are given when the layout is used.
            A field may share its name with a dimension: dimensions are keyword
            arguments, fields are results.
        dimensions: the order of the dimension arguments of :attr:`numba_views`
            (all dimensions the shapes use, each once); by default their order of
            first appearance. Give it when kernels call the views function, so
            that reordering fields cannot swap its arguments.

    Raises:
        ValueError: a name or field name that is not an identifier (or, for a field,
            is a keyword or starts with ``_``), no fields, a
            repeated field, an empty shape, a shape entry that is neither of the
            above, or ``dimensions`` not listing exactly the dimensions used.

    Attributes:
        name: as given.
        names: the field names, in buffer order.
        dimensions: the dimension names, in the order of :attr:`numba_views`'s arguments.
        views_type: the named tuple (one field per buffer field, in order) that
            :meth:`views` and :attr:`numba_views` return.
    """

    def __init__(self, name: str, fields: Iterable[Sequence[Any]], dimensions: Sequence[str] | None = None) -> None:
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"a layout's name must be an identifier, got {name!r}")
        self.name = name
        entries: list[tuple[str, _Shape, str]] = []
        for entry in fields:
            if not isinstance(entry, (tuple, list)) or len(entry) not in (2, 3):
                raise ValueError(f"layout {name!r}: each field is (name, shape) or (name, shape, description); "
                                 f"got {entry!r}")
            field_name, shape = entry[0], entry[1]
            if not isinstance(field_name, str) or not field_name.isidentifier() or field_name.startswith("_") \
                    or keyword.iskeyword(field_name):
                raise ValueError(f"layout {name!r}: field name {field_name!r} must be an identifier, not a keyword "
                                 "and not starting with '_'")
            if any(field_name == e[0] for e in entries):
                raise ValueError(f"layout {name!r}: field {field_name!r} appears twice")
            description = str(entry[2]) if len(entry) == 3 else ""
            entries.append((field_name, self._checked_shape(field_name, shape), description))
        if not entries:
            raise ValueError(f"layout {name!r} has no fields")
        #: (name, shape as products: a tuple of factor tuples, description) per field
        self._fields = tuple(entries)
        self.names = tuple(e[0] for e in entries)
        self._index = {n: i for i, n in enumerate(self.names)}
        used: list[str] = []
        for _, shape, _ in entries:
            used.extend(f for factors in shape for f in factors if isinstance(f, str) and f not in used)
        if dimensions is None:
            self.dimensions = tuple(used)
        else:
            self.dimensions = tuple(dimensions)
            if sorted(self.dimensions) != sorted(used):
                raise ValueError(f"layout {name!r}: dimensions {self.dimensions} must list each of the dimensions "
                                 f"the shapes use once: {tuple(used)}")
        #: a class made at run time (one per layout): mypy sees a tuple subclass
        self.views_type: Callable[..., tuple[Any, ...]] = collections.namedtuple(  # type: ignore[misc]  # a run-time name
            f"{name}_views", self.names)
        self._numba_views: Any = None  # a numba dispatcher (numba has no type hints)

    def _checked_shape(self, field_name: str, shape: Any) -> _Shape:
        if isinstance(shape, (int, str)):
            shape = (shape,)
        shape = tuple(shape)
        if not shape:
            raise ValueError(f"layout {self.name!r}: field {field_name!r} has an empty shape; use (1,) for a scalar")
        return tuple(self._factors(field_name, entry) for entry in shape)

    def _factors(self, field_name: str, entry: Any) -> _Factors:
        """A shape entry as the tuple of its factors (ints and dimension names)."""
        bad = ValueError(f"layout {self.name!r}: shape entry {entry!r} of field {field_name!r} must be a "
                         "non-negative int, a dimension name (an identifier not starting with '_', not "
                         f"{' or '.join(_RESERVED)}) or a product of those such as '6*k'")
        if isinstance(entry, str):
            factors: list[int | str] = []
            for part in entry.split("*"):
                part = part.strip()
                if part.isdigit():
                    factors.append(int(part))
                elif part.isidentifier() and not part.startswith("_") and part not in _RESERVED:
                    factors.append(part)
                else:
                    raise bad
            return tuple(factors)
        if isinstance(entry, bool):
            raise bad
        try:
            entry = operator.index(entry)
        except TypeError:
            raise bad from None
        if entry < 0:
            raise bad
        return (entry,)

    # --- the description --------------------------------------------------------------

    @staticmethod
    def _entry_text(factors: _Factors) -> str:
        return "*".join(map(str, factors))

    def shape_of(self, field_name: str) -> tuple[int | str, ...]:
        """The shape of ``field_name`` as described: ints, and strings for the entries with
        dimensions (``"k"``, ``"6*k"``)."""
        shape = self._fields[self._position(field_name)][1]
        return tuple(f[0] if len(f) == 1 and isinstance(f[0], int) else self._entry_text(f) for f in shape)

    def description(self, field_name: str) -> str:
        """The description given for ``field_name`` ("" if none)."""
        return self._fields[self._position(field_name)][2]

    def summary(self, field_name: str) -> str:
        """``"<shape> <description>"`` of ``field_name``, e.g. ``"(k, 6, m) load Jacobians"``
        (for generated docstrings)."""
        shape = self.shape_of(field_name)
        text = "(" + ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "") + ")"
        description = self.description(field_name)
        return f"{text} {description}" if description else text

    def __repr__(self) -> str:
        return f"BufferLayout({self.name!r}, {[(n, self.shape_of(n)) for n in self.names]!r})"

    def __len__(self) -> int:
        return len(self._fields)

    def __contains__(self, field_name: object) -> bool:
        return field_name in self._index

    def _position(self, field_name: str) -> int:
        try:
            return self._index[field_name]
        except (KeyError, TypeError):
            raise KeyError(f"layout {self.name!r} has no field {field_name!r}; its fields: "
                           f"{', '.join(self.names)}") from None

    def fields_between(self, first: str, last: str) -> tuple[str, ...]:
        """The names of the fields ``first`` … ``last`` (inclusive), in buffer order."""
        i, j = self._position(first), self._position(last)
        if j < i:
            raise ValueError(f"layout {self.name!r}: field {last!r} comes before {first!r}")
        return self.names[i:j + 1]

    def fingerprint(self) -> int:
        """A 32-bit checksum of the description (name, fields, shapes, order, dimension
        order), the same in every process: a changed layout changes it (up to checksum
        collisions)."""
        text = repr((self.name, self.dimensions, [(n, s) for n, s, _ in self._fields]))
        return zlib.crc32(text.encode("utf-8"))

    # --- sizes, offsets, slices -------------------------------------------------------

    def _dimension_values(self, dims: Mapping[str, Any]) -> dict[str, int]:
        unknown = [d for d in dims if d not in self.dimensions]
        if unknown:
            has = ", ".join(self.dimensions) if self.dimensions else "none"
            raise ValueError(f"layout {self.name!r} has no dimension {unknown[0]!r} (its dimensions: {has})")
        missing = [d for d in self.dimensions if d not in dims]
        if missing:
            raise ValueError(f"layout {self.name!r} needs the dimension(s) {', '.join(missing)}")
        values = {}
        for d in self.dimensions:
            v = dims[d]
            try:
                if isinstance(v, bool):
                    raise TypeError
                v = operator.index(v)
            except TypeError:
                raise ValueError(f"layout {self.name!r}: dimension {d} must be an int, got {v!r}") from None
            if v < 0:
                raise ValueError(f"layout {self.name!r}: dimension {d} must be >= 0, got {v}")
            values[d] = v
        return values

    def shapes(self, **dims: int) -> dict[str, tuple[int, ...]]:
        """``{field: shape as ints}`` for the given dimension values."""
        values = self._dimension_values(dims)
        return {n: tuple(math.prod(values[f] if isinstance(f, str) else f for f in factors) for factors in shape)
                for n, shape, _ in self._fields}

    def slices(self, **dims: int) -> dict[str, builtins.slice]:
        """``{field: its slice of the buffer}`` for the given dimension values."""
        out: dict[str, builtins.slice] = {}
        start = 0
        for n, shape in self.shapes(**dims).items():
            stop = start + math.prod(shape)
            out[n] = slice(start, stop)
            start = stop
        return out

    def offsets(self, **dims: int) -> dict[str, int]:
        """``{field: index of its first entry}`` for the given dimension values."""
        return {n: s.start for n, s in self.slices(**dims).items()}

    def offsets_tuple(self, **dims: int) -> tuple[int, ...]:
        """The offsets as a :attr:`views_type` named tuple of ints. As a module global of a
        numba kernel it is a compile-time constant: ``d[at.quaternion + 1]`` compiles to the
        same code as ``d[4]``, for kernels that read a few entries (making views costs
        a reference count update each)."""
        return self.views_type(*self.offsets(**dims).values())

    def slice(self, field_name: str, **dims: int) -> builtins.slice:
        """The slice of ``field_name`` in the buffer."""
        self._position(field_name)
        return self.slices(**dims)[field_name]

    def span(self, first: str, last: str, **dims: int) -> builtins.slice:
        """One slice covering the fields ``first`` … ``last`` (:meth:`fields_between`):
        adjacent fields read together without a copy."""
        self.fields_between(first, last)
        sl = self.slices(**dims)
        return slice(sl[first].start, sl[last].stop)

    def size(self, **dims: int) -> int:
        """The number of entries of the buffer."""
        return sum(math.prod(s) for s in self.shapes(**dims).values())

    def zeros(self, **dims: int) -> FloatArray:
        """A new zeroed float64 buffer of this layout."""
        return np.zeros(self.size(**dims))

    def component_names(self, labels: Mapping[str, Iterable[str]] | None = None, **dims: int) -> tuple[str, ...]:
        """One name per entry of the buffer, in buffer order: ``<field>_<label>`` for the
        fields given labels, ``<field>_<i>`` (``<field>_<i>_<j>`` …) for the others (e.g.
        for Drake's ``namedview``).

        Args:
            labels: ``{field: one label per entry}`` for vector fields, e.g.
                ``{"position": "xyz"}``.
        """
        labels = dict(labels or {})
        for field_name in labels:
            self._position(field_name)
        out: list[str] = []
        for n, shape in self.shapes(**dims).items():
            if n in labels:
                lab = tuple(labels[n])
                if len(shape) != 1 or len(lab) != shape[0]:
                    raise ValueError(f"layout {self.name!r}: {len(lab)} labels for field {n!r} of shape {shape}")
                out.extend(f"{n}_{x}" for x in lab)
            else:
                out.extend(f"{n}_{'_'.join(map(str, i))}" for i in np.ndindex(*shape))
        return tuple(out)

    # --- views ------------------------------------------------------------------------

    def views(self, buf: FloatArray, **dims: int) -> tuple[FloatArray, ...]:
        """Each field as a view (never a copy) of ``buf`` with its shape, as a
        :attr:`views_type` named tuple (``views.J``; ``views._asdict()`` for a dict).

        Raises:
            ValueError: ``buf`` is not a C-contiguous 1-D array of :meth:`size` entries,
                or a dimension is missing, unknown or not a non-negative int.
        """
        shapes = self.shapes(**dims)
        slices = self.slices(**dims)
        size = sum(math.prod(s) for s in shapes.values())
        if not isinstance(buf, np.ndarray) or buf.shape != (size,) or not buf.flags.c_contiguous:
            if not isinstance(buf, np.ndarray):
                got = f"a {type(buf).__name__}"
            elif buf.shape == (size,):
                got = "a non-contiguous array"
            else:
                got = f"shape {buf.shape}"
            where = ", ".join(f"{d}={v}" for d, v in dims.items()) or "no dimensions"
            raise ValueError(f"layout {self.name!r}: the buffer must be a contiguous 1-D array of size {size} "
                             f"({where}), got {got}")
        return self.views_type(*(buf[s].reshape(shapes[n]) for n, s in slices.items()))

    @property
    def numba_views_source(self) -> str:
        """The Python source, generated from the description, of :attr:`numba_views`."""
        lines = [f"def {self.name}_views({', '.join(('buf',) + self.dimensions)}):",
                 f'    """The fields of one {self.name} buffer as views, in order: {", ".join(self.names)}."""',
                 "    _o0 = 0"]
        views = []
        for i, (n, shape, _) in enumerate(self._fields):
            factors = [f for entry in shape for f in entry]
            constant = math.prod(f for f in factors if isinstance(f, int))
            size = [f for f in factors if isinstance(f, str)]
            if constant != 1 or not size:
                size.append(str(constant))
            lines.append(f"    _o{i + 1} = _o{i} + {' * '.join(size)}  # {n}")
            view = f"buf[_o{i}:_o{i + 1}]"
            if len(shape) > 1:
                view += f".reshape(({', '.join(' * '.join(map(str, entry)) for entry in shape)}))"
            views.append(f"        {view},  # {n}")
        lines += ["    return _Views(", *views, "    )"]
        return "\n".join(lines) + "\n"

    @property
    def numba_views(self) -> Any:  # a numba dispatcher (numba has no type hints)
        """A ``numba.njit`` function ``views(buf, *dimensions)`` → the :attr:`views_type`
        named tuple of the fields' views (dimension arguments in the order of :attr:`dimensions`).
        Made once per layout; not cached on disk itself (its source is generated): a
        ``cache=True`` kernel that calls it carries its code in its own cache (see the
        module docstring for when that must be cleared)."""
        if self._numba_views is None:
            namespace = {"_Views": self.views_type}
            exec(compile(self.numba_views_source, f"<BufferLayout {self.name}>", "exec"), namespace)
            self._numba_views = numba.njit(nogil=True)(namespace[f"{self.name}_views"])
        return self._numba_views
