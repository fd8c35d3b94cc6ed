"""The triggers, behind one interface: ``usb`` (relay on the shutter line), ``adb``, ``manual``.

(``sim``, the simulated rig, is in :mod:`.sim.rig`: a USB trigger over a simulated relay.)

A trigger makes both phones take one photo. It does not collect the photos: capture waits
for them to appear on the phones, however they were taken, so every trigger goes through
the same ingest path. ``timeout_s`` is how long capture waits after :meth:`Trigger.fire`.
"""

from __future__ import annotations

import subprocess
import time
from abc import ABC, abstractmethod
from typing import Any, Callable

from ..errors import DeviceError
from .adb import Adb
from .usbrelay import DCTTECH_PID, DCTTECH_VID, UsbRelay, vidpid


class _NotFired(Exception):
    """The relay never closed: safe to retry (the phones did not fire)."""

    def __init__(self, error: DeviceError):
        super().__init__(str(error))
        self.error = error


class Trigger(ABC):
    name: str = "?"
    timeout_s: float = 10.0

    def open(self) -> None:
        """Find and check the hardware (called once before the first shot)."""

    def prepare(self, kind: str, pair_id: str) -> None:
        """About to take ``pair_id`` (the simulator sets its scene here)."""

    @abstractmethod
    def fire(self) -> None:
        """Both phones take a photo now."""

    def after_pair(self, session: Any, kind: str, pair_id: str) -> None:
        """``pair_id`` was committed (the simulator writes its truth here)."""

    def check(self) -> dict[str, Any]:
        """For ``--check``: what was found; raises DeviceError if it is not usable."""
        self.open()
        return {}

    def close(self) -> None:
        pass


class UsbRelayTrigger(Trigger):
    """Closes relay ``channel`` of a HID USB relay board for ``pulse_ms``: the wired remotes fire.

    ``backend`` is a pyusb backend (``usb.backend.IBackend``) for ``usb.core.find``; None is
    libusb, a :class:`~dcdp_capture.capture.sim.relay.SimRelayBackend` is the simulator.
    """

    name = "usb"

    def __init__(
        self, channel: int = 1, pulse_ms: int = 200, vid: int = DCTTECH_VID, pid: int = DCTTECH_PID, backend: Any = None,
        serial: str = "",
    ):
        self.channel, self.pulse_ms, self.vid, self.pid, self.backend = channel, pulse_ms, vid, pid, backend
        self.serial = serial
        self.relay: UsbRelay | None = None

    def open(self) -> None:
        if self.relay is None:
            self.relay = UsbRelay.open(self.vid, self.pid, self.backend, serial=self.serial)
            info = self.relay.info()
            if info.relays and self.channel > info.relays:
                raise DeviceError(
                    f"[trigger] relay_channel is {self.channel} but the {info.product} board "
                    f"{vidpid(self.vid, self.pid)} has {info.relays} relays."
                )

    def check(self) -> dict[str, Any]:
        self.open()
        assert self.relay is not None
        self.relay.set(self.channel, False)  # answering = it takes a command and reports the state back
        info = self.relay.info()
        if info.state >> (self.channel - 1) & 1:
            raise DeviceError(f"the USB relay {vidpid(self.vid, self.pid)} does not open relay {self.channel} when told to.")
        return {"relay": info.as_dict(), "channel": self.channel, "pulse_ms": self.pulse_ms}

    def fire(self) -> None:
        try:
            self._pulse()
        except _NotFired as exc:
            # a board re-plugged between shots comes back on a new handle: one fresh try,
            # only when the close command never reached it (no double shot)
            self.close()
            try:
                self.open()
            except DeviceError:
                raise exc.error from None
            try:
                self._pulse()
            except _NotFired as again:
                raise again.error from None

    def _pulse(self) -> None:
        try:
            self.open()
        except DeviceError as exc:
            raise _NotFired(exc) from None
        relay = self.relay
        assert relay is not None
        try:
            try:
                relay.set(self.channel, True)
            except DeviceError as exc:
                raise _NotFired(exc) from None
            try:
                closed = relay.is_closed(self.channel)
            except DeviceError:
                # gone right after the close command (unplugged): the phones have most likely
                # fired, so their photos are still collected; the next shot reports the board
                closed = True
            if not closed:
                raise DeviceError(
                    f"the USB relay {vidpid(self.vid, self.pid)} reports relay {self.channel} still open after "
                    "the close command; check [trigger] relay_channel."
                )
            time.sleep(self.pulse_ms / 1000)
        finally:
            try:
                relay.set(self.channel, False)  # never leave the shutter line held (even on Ctrl-C)
            except DeviceError:
                pass  # the board is gone; the error that matters is raised above or by the next shot

    def close(self) -> None:
        if self.relay is not None:
            self.relay.close()
            self.relay = None


class AdbTrigger(Trigger):
    """Sends KEYCODE_CAMERA to both phones at once. Looser sync: adb and the camera app add
    tens of ms of jitter (the residuals in the manifest show how much)."""

    name = "adb"

    def __init__(self, adb: Adb, serials: list[str], timeout_s: float = 10.0):
        self.adb, self.serials, self.timeout_s = adb, serials, timeout_s

    def fire(self) -> None:
        # started together, not one after the other: the phones' delays overlap
        self.adb.check_installed()
        procs = [
            (s, subprocess.Popen(self.adb.argv + ["-s", s, "shell", "input keyevent KEYCODE_CAMERA"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=self.adb.env))
            for s in self.serials
        ]
        errors = []
        for serial, proc in procs:
            try:
                out, err = proc.communicate(timeout=self.timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                errors.append(f"phone {serial} did not take the camera key event within {self.timeout_s:.0f} s")
                continue
            if proc.returncode != 0:
                errors.append(f"phone {serial}: {(err or out).strip().splitlines()[0] if (err or out).strip() else 'adb failed'}")
        if errors:
            raise DeviceError("the adb trigger failed: " + "; ".join(errors) + " (check `adb devices`).")

    def check(self) -> dict[str, Any]:
        self.adb.check_installed()
        return {"keyevent": "KEYCODE_CAMERA", "serials": self.serials}


class ManualTrigger(Trigger):
    """The operator presses the remote; capture waits (up to ``timeout_s``) for the new files."""

    name = "manual"

    def __init__(self, prompt: Callable[[str], None], timeout_s: float = 120.0):
        self.prompt, self.timeout_s = prompt, timeout_s
        self.next_id = "?"

    def prepare(self, kind: str, pair_id: str) -> None:
        self.next_id = f"{kind} pair {pair_id}"

    def fire(self) -> None:
        self.prompt(f"press the shutter now for {self.next_id} (waiting up to {self.timeout_s:.0f} s; Ctrl-C stops)")
