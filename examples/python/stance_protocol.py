"""The stance loop protocol, version 3, as ctypes structures (see docs/protocol.md).

Only what docs/protocol.md says: service names, payload layouts and type names, event ids.
"""

import ctypes

MAX_STATES = 8
MAX_INPUTS = 4
SAMPLE_EVENT = 1
# A plant's end of run, on the measurement event service after its last measurement.
END_EVENT = 3
DEAD_EVENT = 2
# answered_seq of a tick no torque answered in time (a deadline miss), and of tick 0.
NO_ANSWER = 2**64 - 1
# command_seq of an estimate made before any command was taken (v3).
NO_COMMAND = 2**64 - 1


def value(v):
    """A binding attribute that may be a property or a method, as a value."""
    return v() if callable(v) else v


def service_name(instance: str, channel: str) -> str:
    """`stance/<instance>/<channel>`, channel one of measurement, estimate, torque."""
    return f"stance/{instance}/{channel}"


class Measurement(ctypes.Structure):
    """stance.v3.Measurement, 136 bytes."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_sample_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("n_states", ctypes.c_uint32),
        ("n_inputs", ctypes.c_uint32),
        ("y", ctypes.c_double * MAX_STATES),
        ("applied_torque_nm", ctypes.c_double * MAX_INPUTS),
        # k-1 when the torque answering tick k-1 arrived in time, NO_ANSWER otherwise (v2).
        ("answered_seq", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "stance.v3.Measurement"


class Estimate(ctypes.Structure):
    """stance.v3.Estimate, 184 bytes."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_sample_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("n_states", ctypes.c_uint32),
        ("updates", ctypes.c_uint32),
        ("x_control", ctypes.c_double * MAX_STATES),
        ("x_now", ctypes.c_double * MAX_STATES),
        ("compute_ns", ctypes.c_uint64),
        # The tick answered by the newest torque taken (efference copy), NO_COMMAND before any (v3).
        ("command_seq", ctypes.c_uint64),
        # Bit i set: measurement seq - i was one of the updates (bit 0 always); 0 = not told (v3).
        ("update_mask", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "stance.v3.Estimate"


class Torque(ctypes.Structure):
    """stance.v3.Torque, 88 bytes."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_sample_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("n_inputs", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("torque_nm", ctypes.c_double * MAX_INPUTS),
        ("iterations", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("solve_ns", ctypes.c_uint64),
        ("objective", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "stance.v3.Torque"


assert ctypes.sizeof(Measurement) == 136
assert ctypes.sizeof(Estimate) == 184
assert ctypes.sizeof(Torque) == 88


def open_channel(iox2, node, instance: str, channel: str, payload):
    """Opens a channel's publish-subscribe and event services; on a type mismatch, raises
    SystemExit with the service's own payload type beside ours."""
    name = iox2.ServiceName.new(service_name(instance, channel))
    try:
        pubsub = node.service_builder(name).publish_subscribe(payload).open_or_create()
    except Exception as e:  # iceoryx2 raises its own error classes
        theirs = describe_existing(iox2, name)
        ours = f"{payload.type_name()}, size {ctypes.sizeof(payload)}, alignment {ctypes.alignment(payload)}"
        raise SystemExit(
            f"error: {service_name(instance, channel)} refused our payload ({type(e).__name__}: {e}): "
            f"ours is {ours}; the service has {theirs}. See docs/protocol.md."
        )
    event = node.service_builder(name).event().open_or_create()
    return pubsub, event


def describe_existing(iox2, name) -> str:
    """The payload type name, size and alignment of an existing publish-subscribe service."""
    import re

    try:
        d = iox2.Service.details(name, iox2.config.global_config(), iox2.MessagingPattern.PublishSubscribe, iox2.ServiceType.Ipc)
    except Exception as e:
        return f"an unreadable configuration ({e})"
    text = f"{d}"
    m = re.search(r'payload: TypeDetail \{.*?data: "([^"]*)".*?size: (\d+),\s*alignment: (\d+)', text, re.S)
    if not m:
        return "a payload of unknown type"
    return f"{m.group(1)}, size {m.group(2)}, alignment {m.group(3)}"
