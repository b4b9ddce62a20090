"""The kernels' types, described without numba: scalars, arrays, tuples,
configuration structs (:func:`record`) and signatures, as the kernels'
modules declare them (``kernel(C1(R1, F8))``). numba's types are made from
them only where numba compiles (:func:`exo_drake.dynamics.jit_numba.
to_numba`), so a process that loads the ahead-of-time kernels never imports
numba."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace


class KernelType:
    """A numba type, described (numba makes it only where it compiles):
    called with argument types, a :class:`Signature`."""

    def __call__(self, *args: "KernelType") -> "Signature":
        return Signature(self, tuple(args))


@dataclass(frozen=True)
class Scalar(KernelType):
    """float64, boolean, int64, uint8, or none (a kernel without a result)."""
    name: str


@dataclass(frozen=True)
class ArrayType(KernelType):
    dtype: Scalar
    ndim: int
    layout: str                 # "C" or "A"
    readonly: bool = False


@dataclass(frozen=True)
class TupleType(KernelType):
    items: tuple


@dataclass(frozen=True)
class RecordType(KernelType):
    """A ``typing.NamedTuple`` class and its fields' types (:func:`record`)."""
    cls: type
    fields: tuple


@dataclass(frozen=True)
class Signature:
    return_type: KernelType
    args: tuple


def _array(dtype: Scalar, ndim: int, layout: str,
           readonly: bool = False) -> ArrayType:
    return ArrayType(dtype, ndim, layout, readonly)


F8 = Scalar("float64")
B1 = Scalar("boolean")
I8 = Scalar("int64")
U8 = Scalar("uint8")
R1 = ArrayType(F8, 1, "A", readonly=True)
R2 = ArrayType(F8, 2, "A", readonly=True)
I1 = ArrayType(I8, 1, "A", readonly=True)
U1 = ArrayType(U8, 1, "A", readonly=True)     # bytes (a serialized message)
C1 = ArrayType(F8, 1, "C")
C2 = ArrayType(F8, 2, "C")
C3 = ArrayType(F8, 3, "C")
# The part of numba's ``types`` the kernels' modules use.
types = SimpleNamespace(Array=_array, float64=F8, boolean=B1, int64=I8,
                        void=Scalar("none"))


def Tuple(items) -> TupleType:
    """A tuple of the given types (numba's ``types.Tuple``)."""
    return TupleType(tuple(items))


def UniTuple(item: KernelType, count: int) -> TupleType:
    return TupleType((item,) * count)


_SCALARS = {"float": F8, "bool": B1, "int": I8}


def record(cls, **fields) -> RecordType:
    """The type of the ``typing.NamedTuple`` class ``cls``. Fields
    annotated ``float`` / ``bool`` / ``int`` are float64 / boolean / int64;
    the others are given in ``fields``: an int = a float array of that
    dimension, or a type (e.g. the :func:`record` of a nested
    configuration). Arrays are C-contiguous: make them with
    :func:`config_array` (numba does not convert the members of a
    struct)."""
    out = []
    for name, ann in cls.__annotations__.items():
        if name in fields:
            f = fields[name]
            out.append(ArrayType(F8, f, "C") if isinstance(f, int) else f)
            continue
        key = (ann if isinstance(ann, str)
               else getattr(ann, "__forward_arg__", None)
               or getattr(ann, "__name__", ""))
        if key not in _SCALARS:
            raise TypeError(f"{cls.__name__}.{name}: annotate float, bool "
                            "or int, or give its type in fields")
        out.append(_SCALARS[key])
    return RecordType(cls, tuple(out))
