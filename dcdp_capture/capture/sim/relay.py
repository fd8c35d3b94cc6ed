"""A simulated dcttech relay board behind pyusb's backend interface (``usb.backend.IBackend``).

:class:`SimRelayBackend` is passed to ``usb.core.find(backend=...)`` exactly where libusb
would be, so the real driver (:mod:`.usbrelay`) runs unchanged against it. The model follows
the dcttech "USBRelayN" board: HID feature reports of 8 bytes on endpoint 0 (SET_REPORT
``[0xFF, n]`` on, ``[0xFD, n]`` off, GET_REPORT serial + state byte), string descriptors,
the ``usbhid`` kernel driver that must be detached before the interface can be claimed,
and the failure modes seen on a rig: board absent, no permission, unplugged mid-session
(every handle then fails with ENODEV, as libusb reports it).

What is wired to a relay is a list of callables ``fn(relay, t_ns)``, called when it closes (the wired
remote fires the phone's shutter on press); :mod:`.phone` phones are wired this way.
"""

from __future__ import annotations

import errno
import time
from dataclasses import dataclass, field
from typing import Callable

import usb.backend
import usb.core

from ..usbrelay import (
    CMD_ALL_OFF,
    CMD_ALL_ON,
    CMD_OFF,
    CMD_ON,
    DCTTECH_PID,
    DCTTECH_VID,
    FEATURE_REPORT,
    HID_GET_REPORT,
    HID_SET_REPORT,
    REPORT_LEN,
    REQ_IN,
    REQ_OUT,
)

_GET_DESCRIPTOR = 6
_LANGID_EN_US = 0x0409


@dataclass
class _DeviceDescriptor:
    """The fields pyusb's Device copies (USB 2.0, table 9-8, plus bus topology)."""

    idVendor: int
    idProduct: int
    address: int
    bLength: int = 18
    bDescriptorType: int = 1
    bcdUSB: int = 0x0110
    bDeviceClass: int = 0
    bDeviceSubClass: int = 0
    bDeviceProtocol: int = 0
    bMaxPacketSize0: int = 8
    bcdDevice: int = 0x0100
    iManufacturer: int = 1
    iProduct: int = 2
    iSerialNumber: int = 0
    bNumConfigurations: int = 1
    bus: int = 1
    port_number: int = 3
    port_numbers: tuple = (3,)
    speed: int = 1  # low speed, as these boards are


@dataclass
class SimRelayBoard:
    """The board's state: relays, plug, kernel driver, and what is wired to each relay."""

    relays: int = 2
    serial: str = "SIM01"
    vid: int = DCTTECH_VID
    pid: int = DCTTECH_PID
    plugged: bool = True
    permission_denied: bool = False
    kernel_driver_active: bool = True
    state: int = 0
    generation: int = 0  # bumps on every re-plug: old handles stay dead, as after re-enumeration
    closes: int = 0  # how many times any relay went from open to closed
    log: list[bytes] = field(default_factory=list)  # every SET_REPORT received
    wiring: dict[int, list[Callable[[int, int], None]]] = field(default_factory=dict)
    claimed: bool = False
    product_string: str | None = None  # another V-USB device on the shared id (e.g. "USBasp"); None: "USBRelayN"

    @property
    def product(self) -> str:
        return self.product_string if self.product_string is not None else f"USBRelay{self.relays}"

    def wire(self, relay: int, on_close: Callable[[int, int], None]) -> None:
        """``on_close(relay, t_ns)`` runs when the relay closes (``t_ns``: host time of the close)."""
        self.wiring.setdefault(relay, []).append(on_close)

    def unplug(self) -> None:
        self.plugged = False
        self.state = 0  # a board without power opens every relay

    def plug(self) -> None:
        self.plugged = True
        self.generation += 1
        self.kernel_driver_active = True  # usbhid binds it again
        self.claimed = False

    def is_closed(self, relay: int) -> bool:
        return bool(self.state >> (relay - 1) & 1)

    def _switch(self, relay: int, closed: bool) -> None:
        if not 1 <= relay <= self.relays:
            return  # the firmware ignores relays it does not have
        was = self.is_closed(relay)
        bit = 1 << (relay - 1)
        self.state = (self.state | bit) if closed else (self.state & ~bit)
        if closed and not was:
            self.closes += 1
            t_ns = time.time_ns()  # one instant for every wired phone: the line closes for all at once
            for fn in self.wiring.get(relay, []):
                fn(relay, t_ns)

    def handle_set_report(self, report: bytes) -> None:
        self.log.append(bytes(report))
        command, relay = report[0], report[1]
        if command == CMD_ON:
            self._switch(relay, True)
        elif command == CMD_OFF:
            self._switch(relay, False)
        elif command in (CMD_ALL_ON, CMD_ALL_OFF):
            for n in range(1, self.relays + 1):
                self._switch(n, command == CMD_ALL_ON)

    def feature_report(self) -> bytes:
        serial = self.serial.encode("ascii")[:5].ljust(5, b"\x00")
        return serial + bytes([0, 0, self.state])


@dataclass
class _Handle:
    board: SimRelayBoard
    generation: int


def _gone() -> usb.core.USBError:
    return usb.core.USBError("No such device (it may have been disconnected)", errno=errno.ENODEV)


class SimRelayBackend(usb.backend.IBackend):
    """A pyusb backend whose bus holds the given simulated boards (none = board absent)."""

    def __init__(self, *boards: SimRelayBoard):
        super().__init__()
        self.boards = list(boards)

    # ------------------------------------------------------------------ enumeration

    def enumerate_devices(self):
        for board in self.boards:
            if board.plugged:
                yield board

    def get_device_descriptor(self, dev: SimRelayBoard) -> _DeviceDescriptor:
        return _DeviceDescriptor(idVendor=dev.vid, idProduct=dev.pid, address=10 + dev.generation)

    def get_parent(self, dev):
        return None

    # ------------------------------------------------------------------ handles

    def open_device(self, dev: SimRelayBoard) -> _Handle:
        if not dev.plugged:
            raise _gone()
        if dev.permission_denied:
            raise usb.core.USBError("Access denied (insufficient permissions)", errno=errno.EACCES)
        return _Handle(dev, dev.generation)

    def _live(self, handle: _Handle) -> SimRelayBoard:
        if not handle.board.plugged or handle.generation != handle.board.generation:
            raise _gone()
        return handle.board

    def close_device(self, handle: _Handle) -> None:
        handle.board.claimed = False

    def is_kernel_driver_active(self, handle: _Handle, intf: int) -> bool:
        return self._live(handle).kernel_driver_active

    def detach_kernel_driver(self, handle: _Handle, intf: int) -> None:
        self._live(handle).kernel_driver_active = False

    def attach_kernel_driver(self, handle: _Handle, intf: int) -> None:
        self._live(handle).kernel_driver_active = True

    def claim_interface(self, handle: _Handle, intf: int) -> None:
        board = self._live(handle)
        if board.kernel_driver_active:  # libusb: LIBUSB_ERROR_BUSY while usbhid holds it
            raise usb.core.USBError("Resource busy", errno=errno.EBUSY)
        board.claimed = True

    def release_interface(self, handle: _Handle, intf: int) -> None:
        self._live(handle).claimed = False

    # ------------------------------------------------------------------ endpoint 0

    def ctrl_transfer(self, handle: _Handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        board = self._live(handle)
        if bmRequestType == 0x80 and bRequest == _GET_DESCRIPTOR and wValue >> 8 == 3:
            return _fill(data, self._string_descriptor(board, wValue & 0xFF))
        if not board.claimed:
            raise usb.core.USBError("Pipe error", errno=errno.EPIPE)
        if bmRequestType == REQ_OUT and bRequest == HID_SET_REPORT and wValue == FEATURE_REPORT:
            if len(data) != REPORT_LEN:  # the firmware's report descriptor: exactly 8 bytes
                raise usb.core.USBError("Pipe error", errno=errno.EPIPE)
            board.handle_set_report(bytes(data))
            return REPORT_LEN
        if bmRequestType == REQ_IN and bRequest == HID_GET_REPORT and wValue == FEATURE_REPORT:
            return _fill(data, board.feature_report())
        raise usb.core.USBError("Pipe error", errno=errno.EPIPE)  # a stall: request not supported

    @staticmethod
    def _string_descriptor(board: SimRelayBoard, index: int) -> bytes:
        if index == 0:
            body = _LANGID_EN_US.to_bytes(2, "little")
        else:
            strings = {1: "www.dcttech.com", 2: board.product}
            if index not in strings:
                raise usb.core.USBError("Pipe error", errno=errno.EPIPE)
            body = strings[index].encode("utf-16-le")
        return bytes([2 + len(body), 3]) + body


def _fill(buffer, payload: bytes) -> int:
    """Copy ``payload`` into pyusb's IN buffer (an array), as much as fits; return the count."""
    n = min(len(buffer), len(payload))
    for i in range(n):
        buffer[i] = payload[i]
    return n
