"""Small helpers shared by the record modules (not public API)."""

from __future__ import annotations

from typing import Any

from numpy.typing import NDArray


def frozen(array: NDArray[Any]) -> NDArray[Any]:
    """Mark ``array`` read-only and return it, so a frozen record stays frozen."""
    array.flags.writeable = False
    return array


def set_field(record: object, name: str, value: Any) -> None:
    """Assign a field of a frozen dataclass from ``__post_init__``."""
    object.__setattr__(record, name, value)
