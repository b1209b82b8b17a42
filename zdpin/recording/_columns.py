"""Component columns for ``send_columns`` built straight from a block's numpy arrays.

Rerun's own ``Archetype.columns(...)`` copies every array (``flatten``) and computes its
partition offsets on each call; a block of 5000 steps then costs more to hand over than to
compute. Here the values become Arrow arrays without a copy (contiguous float64 or float32) and
the offsets of a block length are made once.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pyarrow as pa
import rerun as rr

from zdpin.recording._common import SERIES_ARCHETYPE, Array, series_component

_SCALARS = rr.Scalars.descriptor_scalars()
_POSITIONS = rr.Points3D.descriptor_positions()
_TRANSLATION = rr.Transform3D.descriptor_translation()
_QUATERNION = rr.Transform3D.descriptor_quaternion()
_PARENT = rr.Transform3D.descriptor_parent_frame()
_CHILD = rr.Transform3D.descriptor_child_frame()
_VEC3 = rr.components.Translation3DBatch._ARROW_DATATYPE  # fixed_size_list<float not null>[3]
_VEC4 = rr.components.RotationQuatBatch._ARROW_DATATYPE  # fixed_size_list<float not null>[4]


class _Arrow:
    """A ready Arrow array as a component batch (what a ComponentColumn partitions)."""

    def __init__(self, descriptor: rr.ComponentDescriptor, array: pa.Array) -> None:
        self.descriptor = descriptor
        self.array = array

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self.descriptor

    def as_arrow_array(self) -> pa.Array:
        return self.array


@lru_cache(maxsize=16)
def _offsets(rows: int, width: int) -> Array:
    """Offsets of ``rows`` rows of ``width`` values each (blocks have one or two lengths)."""
    return np.arange(0, rows * width + 1, width, dtype=np.int32)


_SERIES_TYPES = {"": "rerun.components.Scalar", "names": "rerun.components.Name", "colors": "rerun.components.Color"}


@lru_cache(maxsize=64)
def series(name: str, what: str = "") -> rr.ComponentDescriptor:
    """The descriptor of the ``P/series`` component of the plot ``name``: its values, ``names`` or ``colors``."""
    return rr.ComponentDescriptor(
        series_component(name, what), archetype=SERIES_ARCHETYPE, component_type=_SERIES_TYPES[what]
    )


def static(descriptor: rr.ComponentDescriptor, array: pa.Array) -> rr.DescribedComponentBatch:
    """A ready Arrow array as a batch for ``log`` under ``descriptor`` (a legend, a colour)."""
    return rr.DescribedComponentBatch(_Arrow(descriptor, array), descriptor)


#: The Arrow type of each kind of property value (what ``rr.AnyValues`` infers for it).
_PROPERTY_TYPES = {bool: pa.bool_(), float: pa.float64(), str: pa.utf8()}


def properties(values: dict[str, bool | float | str | tuple[float, ...]]) -> list[rr.DescribedComponentBatch]:
    """Property values as the batches ``rr.AnyValues(**values)`` makes, their Arrow types given.

    The values are :func:`~zdpin.recording._values.flat`'s (a bool, float or text each), or a tuple
    of floats. ``AnyValues`` infers each value's type through numpy and pyarrow: about 1 ms a property, and
    5–7 ms for the first in a process (a recording's settings, view and summary are three).
    """
    out = []
    for key, value in values.items():
        if isinstance(value, tuple):
            array = pa.array(value, type=pa.float64())
        else:
            array = pa.array([value], type=_PROPERTY_TYPES[type(value)])
        out.append(static(rr.ComponentDescriptor(key), array))
    return out


def scalars(
    values: Array, descriptor: rr.ComponentDescriptor = _SCALARS, dtype: type[np.floating] = np.float64
) -> rr.ComponentColumn:
    """Scalar rows from values (n,) or (n, k): one row of k scalars per step (``Scalars`` by default).

    ``dtype``: float64, or float32 for a plotted series recorded at :class:`Recorder`'s
    ``precision="float32"`` (Rerun's own ``Scalars`` component is float64).
    """
    v = np.ascontiguousarray(values, dtype=dtype)
    n = v.shape[0]
    width = v.size // n if n else 1
    return rr.ComponentColumn(descriptor, _Arrow(descriptor, pa.array(v.reshape(-1))), offsets=_offsets(n, width))


def _vectors(descriptor: rr.ComponentDescriptor, values: Array, dtype: pa.DataType) -> rr.ComponentColumn:
    v = np.ascontiguousarray(values, dtype=np.float32)
    flat = pa.array(v.reshape(-1))
    array = pa.FixedSizeListArray.from_arrays(flat, type=dtype)
    return rr.ComponentColumn(descriptor, _Arrow(descriptor, array), offsets=_offsets(v.shape[0], 1))


def positions(values: Array) -> rr.ComponentColumn:
    """``Points3D`` positions (n, 3): one point per step."""
    return _vectors(_POSITIONS, values, _VEC3)


def translations(values: Array) -> rr.ComponentColumn:
    """``Transform3D`` translations (n, 3), one per step."""
    return _vectors(_TRANSLATION, values, _VEC3)


def quaternions(values: Array) -> rr.ComponentColumn:
    """``Transform3D`` quaternions (n, 4; xyzw), one per step."""
    return _vectors(_QUATERNION, values, _VEC4)


@lru_cache(maxsize=64)
def _repeated(text: str, rows: int) -> pa.Array:
    """``rows`` copies of ``text`` as an Arrow string array, made from its buffers."""
    raw = text.encode("utf-8")
    offsets = np.arange(rows + 1, dtype=np.int32) * np.int32(len(raw))
    return pa.StringArray.from_buffers(rows, pa.py_buffer(offsets), pa.py_buffer(raw * rows))


def frames(parent: str, child: str, rows: int) -> list[rr.ComponentColumn]:
    """``Transform3D`` parent and child frame names, the same on every one of ``rows`` rows.

    The viewer reads a transform's frames from its own row, so a joint's names come with every
    row; one name repeated compresses to almost nothing in the file.
    """
    return [
        rr.ComponentColumn(_PARENT, _Arrow(_PARENT, _repeated(parent, rows)), offsets=_offsets(rows, 1)),
        rr.ComponentColumn(_CHILD, _Arrow(_CHILD, _repeated(child, rows)), offsets=_offsets(rows, 1)),
    ]
