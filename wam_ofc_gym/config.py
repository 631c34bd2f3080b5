"""One rule for the option dataclasses (cost weights, perturbations): accept the object, a dict, or None."""

from __future__ import annotations

from dataclasses import fields


def dataclass_from_any(cls, value, *, arg: str, what: str):
    """``value`` as an instance of the dataclass ``cls``.

    Args:
        cls: a dataclass whose fields all have defaults.
        value: ``None`` (the defaults), an instance of ``cls`` (returned as is), or a dict of field overrides.
        arg: the argument's name, for the error message (e.g. ``"cost_weights"``).
        what: what one field is called in the error message (e.g. ``"cost weight"``).

    Raises:
        ValueError: a dict with unknown keys (the message lists the allowed ones), or another type.
    """
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        names = {f.name for f in fields(cls)}
        unknown = set(value) - names
        if unknown:
            raise ValueError(f"unknown {what}(s) {sorted(unknown)}; allowed: {sorted(names)}")
        return cls(**value)
    raise ValueError(f"{arg} must be a {cls.__name__} or a dict, got {type(value).__name__}")
