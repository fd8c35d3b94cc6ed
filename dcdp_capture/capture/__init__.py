"""Capture: fire both phones (USB relay, adb key event, manual, simulator), pull the photos,
pair them by capture time, correct the phones' clocks and record everything in the manifest.

Modules: ``usbrelay`` (the relay driver), ``trigger`` (the four triggers), ``adb`` (the adb client), ``sources`` (adb / folder photo
sources), ``phototime`` (EXIF capture times), ``sync`` (clock offsets, pairing), ``ingest``
(pairs into the session), ``preflight`` (``--check``), ``run`` (the capture loop); ``sim/`` the
simulated hardware at its real interfaces: ``phone`` (a phone's storage, clock and shutter;
``phone_state`` its state on disk), ``adb`` (a fake adb executable), ``relay`` (a relay board
as a pyusb backend) and ``rig`` (two phones wired to one relay: the ``sim`` trigger).
"""
