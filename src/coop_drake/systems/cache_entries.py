"""Cache entries that hold Python objects in a Drake ``LeafSystem``."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer


def object_value_producer(calc) -> ValueProducer:
    """A ValueProducer whose cached value is any Python object set by ``calc``.

    Args:
        calc: ``calc(context, abstract_value)``; it stores its result with
            ``abstract_value.set_value(obj)``.
    """
    return ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=calc)
