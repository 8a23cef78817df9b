"""The hfpc bus contract for Python (docs/bus.md).

`messages` (generated from crates/hfpc-msgs: structures, constants, service names) and `bus`
(hand-written helpers: QoS of the services, command validation), all importable from here:

    from hfpc_contract import JointState, ServiceNames, latest_value
"""

from .messages import *  # noqa: F401,F403
from .bus import event, latest_value, safety_event, validate_motor_command  # noqa: F401
