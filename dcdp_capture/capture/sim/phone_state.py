"""A simulated phone's state on disk, shared by the fake adb (adb.py) and the phone model (phone.py).

``ROOT/SERIAL/phone.json`` is the whole state; ``adb.txt`` repeats its scalars as KEY=VALUE,
which the fake adb reads without the json module (it runs with ``python -S``: stdlib only, and
only cheap modules, since adb is called several times per shot).
"""

from __future__ import annotations

import os

ENV = "DCDP_FAKE_PHONES"



def state_path(root, serial: str) -> str:
    return os.path.join(os.fspath(root), serial, "phone.json")


def load_state(root, serial: str) -> dict | None:
    import json  # json pulls in re (~20 ms of start-up): only the phone model reads phone.json

    try:
        with open(state_path(root, serial)) as fh:
            return json.load(fh)
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def save_state(root, serial: str, state: dict) -> None:
    """phone.json (the whole state) and adb.txt (its scalars as KEY=VALUE, what fake adb reads)."""
    import json

    folder = os.path.dirname(state_path(root, serial))
    flat = "".join(f"{k}={v}\n" for k, v in state.items() if isinstance(v, (str, int, float, bool)) or v is None)
    for name, text in (("adb.txt", flat), ("phone.json", json.dumps(state, indent=1))):
        tmp = os.path.join(folder, f".{name}.{os.getpid()}.tmp")
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, os.path.join(folder, name))


def load_flat(root, serial: str) -> dict | None:
    """The state's scalars from adb.txt, typed back (int, float, bool, None, str)."""
    try:
        with open(os.path.join(os.fspath(root), serial, "adb.txt")) as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        return None
    out: dict = {}
    for line in lines:
        key, _, text = line.partition("=")
        out[key] = _scalar(text)
    return out


def _scalar(text: str):
    if text in ("True", "False"):
        return text == "True"
    if text == "None":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def phone_time_ns(state: dict, host_ns: int) -> int:
    """The phone's clock: host time + skew, drifting by ``drift_ppm`` since ``ref_ns``."""
    drift = state.get("drift_ppm", 0.0) * 1e-6 * (host_ns - state.get("ref_ns", host_ns))
    return int(host_ns + state.get("skew_ns", 0) + drift)


def local_path(root, serial: str, remote: str) -> str:
    return os.path.join(os.fspath(root), serial, "storage", remote.lstrip("/"))


def serials(root) -> list[str]:
    root = os.fspath(root)
    if not os.path.isdir(root):
        return []
    return sorted(n for n in os.listdir(root) if os.path.isfile(os.path.join(root, n, "adb.txt")))
