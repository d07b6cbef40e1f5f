"""This project's own protobuf messages, declared in code (no protoc step), in package ``seasar``.

Equivalent ``.proto`` (file ``seasar/messages.proto``, proto3)::

    message VehicleState {          // sar/<kind>/<id>/telemetry
      uint64 stamp_ns = 1;          // simulated time [ns]
      uint32 system_id = 2;         // MAVLink system id
      double north_m = 3; double east_m = 4; double down_m = 5;   // local NED about the area origin
      double lat_deg = 6; double lon_deg = 7; double alt_m = 8;   // geodetic, alt above mean sea level
      float vn_m_s = 9; float ve_m_s = 10; float vd_m_s = 11;     // NED velocity
      float roll_rad = 12; float pitch_rad = 13; float yaw_rad = 14;
      float battery_wh = 15; float battery_pct = 16;             // residual energy, % of E_max
      uint32 mode = 17; string mode_name = 18;                   // ArduPilot custom mode number and name
      bool armed = 19;
      uint32 landed_state = 20;     // MAV_LANDED_STATE: 0 undefined, 1 on ground, 2 in air, 3 takeoff, 4 landing
      bool charging = 21;           // on a charging deck and receiving energy
      uint32 docked_on = 22;        // system id of the USV the UAV sits on, 0 = none
      bool disabled = 23;           // a fault put it out of action (motors, engine): MAV_STATE_EMERGENCY
      bool agent_standby = 24;      // its onboard agent stands back: an operator or a failsafe has it
    }
    message CameraDetections {      // sar/sim/uav/<id>/camera, sar/sim/usv/<id>/sensor
      uint64 stamp_ns = 1;
      double north_m = 2; double east_m = 3; double down_m = 4; float yaw_rad = 5;  // sensor pose (NED)
      repeated uint32 rows = 6;     // packed; row = north cell index
      repeated uint32 cols = 7;     // packed; col = east cell index
      repeated bool theta = 8;      // packed; Eq. (1) observation per cell
      float cell_m = 9;             // grid cell side [m]
    }
"""

from __future__ import annotations

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

_F = descriptor_pb2.FieldDescriptorProto

_VEHICLE_STATE = [
    ("stamp_ns", _F.TYPE_UINT64),
    ("system_id", _F.TYPE_UINT32),
    ("north_m", _F.TYPE_DOUBLE),
    ("east_m", _F.TYPE_DOUBLE),
    ("down_m", _F.TYPE_DOUBLE),
    ("lat_deg", _F.TYPE_DOUBLE),
    ("lon_deg", _F.TYPE_DOUBLE),
    ("alt_m", _F.TYPE_DOUBLE),
    ("vn_m_s", _F.TYPE_FLOAT),
    ("ve_m_s", _F.TYPE_FLOAT),
    ("vd_m_s", _F.TYPE_FLOAT),
    ("roll_rad", _F.TYPE_FLOAT),
    ("pitch_rad", _F.TYPE_FLOAT),
    ("yaw_rad", _F.TYPE_FLOAT),
    ("battery_wh", _F.TYPE_FLOAT),
    ("battery_pct", _F.TYPE_FLOAT),
    ("mode", _F.TYPE_UINT32),
    ("mode_name", _F.TYPE_STRING),
    ("armed", _F.TYPE_BOOL),
    ("landed_state", _F.TYPE_UINT32),
    ("charging", _F.TYPE_BOOL),
    ("docked_on", _F.TYPE_UINT32),
    ("disabled", _F.TYPE_BOOL),
    ("agent_standby", _F.TYPE_BOOL),
]

_CAMERA_DETECTIONS = [
    ("stamp_ns", _F.TYPE_UINT64),
    ("north_m", _F.TYPE_DOUBLE),
    ("east_m", _F.TYPE_DOUBLE),
    ("down_m", _F.TYPE_DOUBLE),
    ("yaw_rad", _F.TYPE_FLOAT),
    ("rows", _F.TYPE_UINT32, True),
    ("cols", _F.TYPE_UINT32, True),
    ("theta", _F.TYPE_BOOL, True),
    ("cell_m", _F.TYPE_FLOAT),
]


def _message(fdp: descriptor_pb2.FileDescriptorProto, name: str, fields: list[tuple]) -> None:
    msg = fdp.message_type.add(name=name)
    for number, spec in enumerate(fields, start=1):
        fname, ftype = spec[0], spec[1]
        repeated = len(spec) > 2 and spec[2]
        f = msg.field.add(name=fname, number=number, type=ftype)
        f.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
        f.json_name = fname  # keep snake_case names in JSON views


def _build() -> descriptor_pool.DescriptorPool:
    fdp = descriptor_pb2.FileDescriptorProto(name="seasar/messages.proto", package="seasar", syntax="proto3")
    _message(fdp, "VehicleState", _VEHICLE_STATE)
    _message(fdp, "CameraDetections", _CAMERA_DETECTIONS)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return pool


_POOL = _build()
VehicleStatePb = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("seasar.VehicleState"))
CameraDetectionsPb = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("seasar.CameraDetections"))
