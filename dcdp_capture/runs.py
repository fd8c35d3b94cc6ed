"""Training runs: the one continuation rule of both trainers (stereo/train.py and difuse/trainer.py).

A run folder (``--out``) that holds a run is continued by the same command again, from its last
checkpoint, as every other stage resumes its own work. What defines the run (the data, the model,
the crop, the batch, the learning rate, the loss, the seed) may not change on the way: a changed
setting is refused with one sentence that names it and its stored value, and says how to start a
new run instead. Only the length may change (``--steps`` / ``--epochs`` may grow).

Both trainers speak one vocabulary: ``crop_wh`` (``--size WxH``) and ``batch_size`` (``--batch``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

from .errors import DcdpError


def comparable(value: Any) -> Any:
    """Tuples and lists compare equal (a stored JSON list vs a config tuple)."""
    if isinstance(value, (list, tuple)):
        return [comparable(v) for v in value]
    if isinstance(value, dict):
        return {k: comparable(v) for k, v in value.items()}
    return value


def changed_settings(stored: Mapping[str, Any], now: Mapping[str, Any], fixed: Iterable[str],
                     before: Mapping[str, Any] | None = None) -> list[str]:
    """The keys of ``fixed`` whose value differs between a run's stored settings and ``now``.

    ``before``: the value a key had in runs saved before it existed (such a run was trained with
    it); a key missing from ``stored`` and from ``before`` is not compared.
    """
    before = before or {}
    out = []
    for key in fixed:
        if key in stored or key in before:
            was = stored.get(key, before.get(key))
            if comparable(was) != comparable(now[key]):
                out.append(key)
    return out


def check_continuation(run: Path, stored: Mapping[str, Any], now: Mapping[str, Any], fixed: Iterable[str],
                       before: Mapping[str, Any] | None = None, flags: Mapping[str, str] | None = None) -> None:
    """Refuse to continue ``run`` with other defining settings (module docstring); ``flags`` maps a
    key to its command-line option for the message."""
    changed = changed_settings(stored, now, fixed, before)
    if not changed:
        return
    flags = flags or {}
    was = {k: stored.get(k, (before or {}).get(k)) for k in changed}
    said = ", ".join(f"{flags.get(k, k)} {_show(was[k])} (now {_show(now[k])})" for k in changed)
    raise DcdpError(f"{run} holds a run trained with {said}; re-run with the stored value to continue it, "
                    f"or choose another --out for a new run.")


def _show(value: Any) -> str:
    if isinstance(value, (list, tuple)) and len(value) == 2 and all(isinstance(v, int) for v in value):
        return f"{value[0]}x{value[1]}"  # a size
    return repr(value)
