"""The simulated rig at its real interfaces: what `dcdp capture --trigger sim` and the tests drive.

``phone`` (a phone's storage, skewed clock and shutter; ``phone_state`` its state on disk),
``adb`` (a fake ``adb`` executable serving those phones, stdlib only), ``relay`` (a relay board
as a pyusb backend, wired to the phones' shutters) and ``rig`` (two phones, one relay, the scene
renderer of dcdp_capture.sim: the ``sim`` trigger).
"""
