"""Helpers on top of the generated contract (hand-written; the values they use are the
generated constants of `messages`).

The builder helpers apply the QoS every party opens the services with (docs/bus.md):
iceoryx2 refuses an open whose settings differ from the creator's.
"""

import math

from .messages import (
    MAX_JOINTS,
    MAX_NODES,
    MAX_NOTIFIERS,
    MAX_SUBSCRIBERS,
    RECORDER_BUFFER_DEPTH,
    REFUSAL_BAD_FLAG,
    REFUSAL_JOINT_COUNT,
    REFUSAL_NO_SEQUENCE,
    REFUSAL_NON_FINITE,
    REFUSAL_OUT_OF_RANGE,
    SAFETY_MAX_NOTIFIERS,
)


def latest_value(builder):
    """Apply the bus's "latest value" QoS (docs/bus.md) to a publish-subscribe builder.

    The service allows subscriber queues up to RECORDER_BUFFER_DEPTH (for recorders); a live
    subscriber asks for 1 with `subscriber_builder().buffer_size(1)`. History 1 lets a late
    joiner read the current value; one publisher per service."""
    return (
        builder.subscriber_max_buffer_size(RECORDER_BUFFER_DEPTH)
        .history_size(1)
        .enable_safe_overflow(True)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
    )


def event(builder):
    """Apply the bus's event-service settings (docs/bus.md) to an event builder."""
    return builder.max_notifiers(MAX_NOTIFIERS).max_listeners(MAX_SUBSCRIBERS).max_nodes(MAX_NODES)


def safety_event(builder):
    """The settings of the `<root>/safety` event service (any process may notify)."""
    return (
        builder.max_notifiers(SAFETY_MAX_NOTIFIERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
    )


def validate_motor_command(cmd, n_joints: int, max_abs_voltage_v: float) -> int:
    """0 when the command is acceptable, else the refusal code (the checks of
    crates/hfpc-msgs/src/validate.rs): seq 0, a joint count other than the model's, an enable
    flag other than 0/1, a non-finite voltage or one beyond ±max_abs_voltage_v (10 × the
    supply)."""
    if cmd.header.seq == 0:
        return REFUSAL_NO_SEQUENCE
    if cmd.n_joints != n_joints or cmd.n_joints > MAX_JOINTS:
        return REFUSAL_JOINT_COUNT
    if cmd.enable > 1:
        return REFUSAL_BAD_FLAG
    for k in range(n_joints):
        v = cmd.voltage_v[k]
        if not math.isfinite(v):
            return REFUSAL_NON_FINITE
        if abs(v) > max_abs_voltage_v:
            return REFUSAL_OUT_OF_RANGE
    return 0
