"""MAVLink enums the autopilot pieces share, named once (imported by base.py and the protocol mixins)."""

from __future__ import annotations

from seasar.bridges.mavlink import mav

# MAVLink enums used here, named once.
CUSTOM_MODE_ENABLED = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
SAFETY_ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED
ACCEPTED = mav.MAV_RESULT_ACCEPTED
DENIED = mav.MAV_RESULT_DENIED
UNSUPPORTED = mav.MAV_RESULT_UNSUPPORTED
FAILED = mav.MAV_RESULT_FAILED
TEMP_REJECTED = mav.MAV_RESULT_TEMPORARILY_REJECTED
