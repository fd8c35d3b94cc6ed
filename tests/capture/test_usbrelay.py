"""The relay driver and the USB trigger against the simulated dcttech board (a pyusb backend)."""

from __future__ import annotations

import errno

import pytest
import usb.core

from dcdp_capture.capture.sim.relay import SimRelayBackend, SimRelayBoard
from dcdp_capture.capture.trigger import UsbRelayTrigger
from dcdp_capture.capture.usbrelay import FEATURE_REPORT, HID_SET_REPORT, REQ_OUT, UsbRelay
from dcdp_capture.errors import DeviceError


def test_open_detaches_the_hid_driver_and_reads_the_board():
    board = SimRelayBoard(relays=4, serial="AB12C")
    relay = UsbRelay.open(backend=SimRelayBackend(board))
    assert board.kernel_driver_active is False
    info = relay.info()
    assert (info.product, info.serial, info.relays, info.state) == ("USBRelay4", "AB12C", 4, 0)


def test_set_reports_follow_the_protocol_and_state_reads_back():
    board = SimRelayBoard(relays=2)
    relay = UsbRelay.open(backend=SimRelayBackend(board))
    relay.set(2, True)
    assert relay.state() == 0b10 and relay.is_closed(2) and not relay.is_closed(1)
    relay.set(2, False)
    assert relay.state() == 0
    assert board.log == [bytes([0xFF, 2, 0, 0, 0, 0, 0, 0]), bytes([0xFD, 2, 0, 0, 0, 0, 0, 0])]


def test_the_simulated_board_stalls_on_a_wrong_report_length():
    board = SimRelayBoard()
    relay = UsbRelay.open(backend=SimRelayBackend(board))
    relay.state()  # claims the interface
    with pytest.raises(usb.core.USBError) as exc:
        relay.device.ctrl_transfer(REQ_OUT, HID_SET_REPORT, FEATURE_REPORT, 0, bytes([0xFF, 1, 0]))
    assert exc.value.errno == errno.EPIPE and board.state == 0


def test_absent_board_names_vid_pid_and_what_to_check():
    with pytest.raises(DeviceError, match=r"16c0:05df.*plugged in.*udev"):
        UsbRelay.open(backend=SimRelayBackend())
    other = SimRelayBoard(vid=0x1234, pid=0x5678)
    with pytest.raises(DeviceError, match="16c0:05df"):
        UsbRelay.open(backend=SimRelayBackend(other))


def test_no_permission_points_at_the_udev_rule():
    with pytest.raises(DeviceError, match="udev rule"):
        UsbRelay.open(backend=SimRelayBackend(SimRelayBoard(permission_denied=True))).state()


def test_fire_pulses_the_channel_and_leaves_it_open():
    board = SimRelayBoard()
    seen = []
    board.wire(1, lambda relay, t_ns: seen.append((relay, board.is_closed(1))))
    trig = UsbRelayTrigger(channel=1, pulse_ms=10, backend=SimRelayBackend(board))
    trig.fire()
    trig.fire()
    assert seen == [(1, True), (1, True)] and board.state == 0
    assert [r[0] for r in board.log] == [0xFF, 0xFD, 0xFF, 0xFD]


def test_channel_beyond_the_board_is_refused():
    trig = UsbRelayTrigger(channel=3, backend=SimRelayBackend(SimRelayBoard(relays=2)))
    with pytest.raises(DeviceError, match="relay_channel is 3.*has 2 relays"):
        trig.open()


def test_unplug_mid_session_is_a_clear_error_and_replug_recovers():
    board = SimRelayBoard()
    trig = UsbRelayTrigger(pulse_ms=10, backend=SimRelayBackend(board))
    trig.fire()
    board.unplug()
    with pytest.raises(DeviceError, match="stopped answering.*unplugged"):
        trig.fire()
    assert board.closes == 1  # nothing fired while it was away
    board.plug()  # a new handle after re-enumeration; the driver reopens and detaches usbhid again
    trig.fire()
    assert board.closes == 2 and board.state == 0


def test_check_reports_the_board():
    trig = UsbRelayTrigger(backend=SimRelayBackend(SimRelayBoard(serial="XY9")))
    data = trig.check()
    assert data["relay"]["vid_pid"] == "16c0:05df" and data["relay"]["serial"] == "XY9"


def test_another_v_usb_device_on_the_shared_id_is_not_taken_for_the_relay():
    programmer = SimRelayBoard(serial="PRG01", product_string="USBasp")  # enumerated first, same 16c0:05df
    board = SimRelayBoard(serial="RLY01")
    relay = UsbRelay.open(backend=SimRelayBackend(programmer, board))
    relay.set(1, True)
    assert board.is_closed(1) and not programmer.log  # nothing was written to the other device
    with pytest.raises(DeviceError, match=r"1 other device\(s\) use that id \(USBasp\), none says \"USBRelay\""):
        UsbRelay.open(backend=SimRelayBackend(SimRelayBoard(product_string="USBasp")))


def test_the_serial_picks_one_of_several_boards_and_without_it_they_are_named():
    a, b = SimRelayBoard(serial="AAAAA"), SimRelayBoard(serial="BBBBB")
    backend = SimRelayBackend(a, b)
    with pytest.raises(DeviceError, match=r"2 USB relay boards 16c0:05df are plugged in \(serials 'AAAAA', 'BBBBB'\); set \[trigger\] relay_serial"):
        UsbRelay.open(backend=backend)
    trig = UsbRelayTrigger(channel=2, pulse_ms=10, backend=backend, serial="BBBBB")
    trig.open()
    trig.relay.set(2, True)
    assert b.is_closed(2) and not a.is_closed(2) and not any(r[0] == 0xFF for r in a.log)
    with pytest.raises(DeviceError, match=r"no USB relay board 16c0:05df with serial 'CCCCC' \(found: 'AAAAA', 'BBBBB'\)"):
        UsbRelay.open(backend=SimRelayBackend(SimRelayBoard(serial="AAAAA"), SimRelayBoard(serial="BBBBB")), serial="CCCCC")
