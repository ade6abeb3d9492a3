"""What a pure function made of each distinct value seen so far: the batched simulator and the
batched laws build a campaign chunk's per-run objects (vehicle constants, load and wind sources,
vehicle rows, laws) once per distinct input, since the runs of a chunk share most of them.

:class:`Distinct` looks a key up by identity first (no hash of a 27-field vehicle for the
object the runs share), then by value; an unhashable key is made every time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


class Distinct:
    """:meth:`get` ``(key, make, *args)`` is ``make(*args)``, made once per distinct ``key``:
    the same object (looked up by identity), else an equal one; an unhashable key (a hand-built
    configuration holding lists) is made every time. The keys must stay alive while the table
    is used (their ids are not reused meanwhile): the caller's runs hold them."""

    def __init__(self) -> None:
        self.by_id: dict[int, Any] = {}
        self.by_value: dict[Any, Any] = {}

    def get(self, key, make: Callable[..., Any], *args) -> Any:
        r = self.by_id.get(id(key))
        if r is not None:
            return r
        try:
            r = self.by_value.get(key)
        except TypeError:
            return make(*args)
        if r is None:
            r = self.by_value[key] = make(*args)
        self.by_id[id(key)] = r
        return r


def per_distinct(items: Sequence, make: Callable[[Any], Any]) -> list:
    """``[make(x) for x in items]`` with ``make`` called once per distinct item (the same
    object, else an equal one: runs often share the nominal or an identical vehicle or part of
    the world); ``make`` must be a pure function of its item."""
    made = Distinct()
    return [made.get(x, make, x) for x in items]
