"""Who flies the vehicle: the onboard agent, or someone who took it from it (an operator, a failsafe).

A ground station takes a vehicle by changing its mode (LOITER, BRAKE, RTL, LAND; a boat's MANUAL, HOLD,
LOITER, RTL), and so does an autopilot failsafe. The agent notices that the vehicle is no longer in the mode
it last commanded, stands back (it sends no commands, gives up its charging role, and its telemetry says
``agent_standby``), and takes the vehicle back when it is handed back: put in one of the agent's own modes
other than the one it was taken in (GUIDED for a UAV; GUIDED, AUTO or HOLD for a USV). After a failsafe the
agent also takes back a vehicle that is down on the water or a deck with a GPS fix, so that a UAV that
landed on a GPS loss relaunches once its fix is back, and one that a battery failsafe put on the water asks
for a deck.
"""

from __future__ import annotations

from dataclasses import dataclass

from seasar.bridges.mavlink import mav

OURS, TAKEN, STANDING, BACK = "ours", "taken", "standing", "back"


@dataclass
class Override:
    agent_modes: tuple[str, ...]
    taken_in: str | None = None  # the mode the vehicle was taken in, while the agent stands back
    by: str = ""  # "an operator" or "a failsafe"

    def check(self, client: object, landed: bool) -> str:
        """``ours``, ``taken`` (just now), ``standing`` (still someone else's) or ``back`` (just handed back)."""
        hb = client.latest.get("HEARTBEAT")
        if hb is None:
            return OURS if self.taken_in is None else STANDING
        mode = client.mode_name()
        if self.taken_in is None:
            wanted = client.commanded_mode
            if wanted is None or mode == wanted or mode in ("", str(hb.custom_mode)):
                return OURS
            if client.heartbeats < client.commanded_at_hb + 2:  # a heartbeat from before the command, maybe
                return OURS
            self.taken_in = mode
            self.by = "a failsafe" if hb.system_status >= mav.MAV_STATE_CRITICAL else "an operator"
            return TAKEN
        st = client.latest.get("SYS_STATUS")
        gps = st is None or bool(st.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_GPS)
        usable = hb.system_status != mav.MAV_STATE_EMERGENCY and gps  # a low battery is the agent's to handle
        if (mode in self.agent_modes and mode != self.taken_in) or (
            self.by == "a failsafe" and usable and landed
        ):
            self.taken_in = None
            client.commanded_mode = None  # the next command the agent sends sets it again
            return BACK
        return STANDING
