"""The markers an RViz MarkerArray display holds after the arrays it received, in order.

For the messages of rospy, rclpy or a test's stand-in class: ``action`` ADD (0) adds or
replaces the marker of its (ns, id), DELETE (2) removes it, DELETEALL (3) removes all.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

ADD, DELETE, DELETEALL = 0, 2, 3


def apply_array(
    state: dict[tuple[str, int], Any], array: Any, keep: Callable[[Any], Any] = lambda m: m
) -> dict[tuple[str, int], Any]:
    """Apply one MarkerArray to ``state`` ((ns, id) -> ``keep(marker)``) and return it.

    ``keep`` copies what the test needs of a marker when the sender reuses its messages.
    """
    for m in array.markers:
        if m.action == DELETEALL:
            state.clear()
        elif m.action == DELETE:
            state.pop((m.ns, m.id), None)
        elif m.action == ADD:
            state[(m.ns, m.id)] = keep(m)
        else:
            raise AssertionError(f"unexpected marker action {m.action}")
    return state


def marker_state(arrays: Iterable[Any]) -> dict[tuple[str, int], Any]:
    """The state after all ``arrays`` (received messages), from none."""
    state: dict[tuple[str, int], Any] = {}
    for array in arrays:
        apply_array(state, array)
    return state
