"""Documented config fields: :func:`doc` declares a dataclass field with its meaning.

Every leaf of the training and evaluation schemas is declared with :func:`doc`, so the
meaning, unit, valid range and source of each key live next to its type and default;
``python scripts/config_docs.py`` renders them into ``docs/configuration.md`` and a test
fails when a key lacks them or the committed page is stale.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable
from dataclasses import MISSING, dataclass
from typing import Any

DOC_KEY = "quadrl_doc"


@dataclass(frozen=True)
class FieldDoc:
    """What a config key means.

    Attributes:
        help: one sentence: what the key does.
        unit: SI unit (or ``deg``, ``deg/s``, ``frames``...); empty for none.
        valid: the valid values, as checked before any work starts.
        source: where the default comes from: ``Table N`` / ``Eq. N`` / ``Sec. N`` (the
            paper), ``DISC`` (Han & Sung 2019 and its code), ``decision N`` (row N of
            ``docs/deviations.md``) or ``quadrl`` (an engineering choice with no paper
            counterpart).
    """

    help: str
    unit: str = ""
    valid: str = ""
    source: str = "quadrl"


def doc(
    default: Any = MISSING,
    *,
    factory: Callable[[], Any] | None = None,
    help: str,
    unit: str = "",
    valid: str = "",
    source: str = "quadrl",
) -> Any:
    """A ``dataclasses.field`` carrying a :class:`FieldDoc` in its metadata.

    Args:
        default: the default value (immutable).
        factory: a default factory instead of ``default`` (lists, nested dataclasses).
        help: see :class:`FieldDoc`. unit, valid, source: likewise.
    """
    meta = {DOC_KEY: FieldDoc(help=help, unit=unit, valid=valid, source=source)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def field_doc(f: dataclasses.Field) -> FieldDoc | None:
    """The :class:`FieldDoc` of a dataclass field, or None where it has none."""
    return f.metadata.get(DOC_KEY)


def did_you_mean(key: str, valid: list[str]) -> str:
    """`` (did you mean KEY?)`` for the valid key with the same last part (the one sharing
    the most leading parts with ``key`` where several do: ``scenario.params.arm_length`` ->
    ``scenario.arm_length``, not ``env.params.arm_length``), else the closest spelling,
    else ``""``: the hint of an unknown config key's one-line error."""
    parts = key.split(".")
    same_leaf = [v for v in valid if v.rsplit(".", 1)[-1] == parts[-1]]
    same_leaf.sort(key=lambda v: -_shared_prefix(parts, v.split(".")))  # stable: ties keep order
    close = same_leaf or difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def _shared_prefix(a: list[str], b: list[str]) -> int:
    """How many leading dotted parts ``a`` and ``b`` share."""
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n
