#!/usr/bin/env python3
"""An external plant for stance, in plain Python (no numpy): a single inverted pendulum,
I0 θ̈ = m g L sin θ + u, integrated by RK4. It owns the clock: ticks on absolute deadlines
t_k = t_0 + k δ, publishes measurement k at t_k and applies the torque answering tick k-1
over [t_k, t_k+1) (holding the last one after a miss). Talks only docs/protocol.md.

    python plant.py --instance lab [--rate-hz 50] [--duration 5] [--theta0-deg 2] [--out DIR]
"""

import argparse
import json
import math
import os
import signal
import sys
import time

import iceoryx2 as iox2

import stance_protocol as sp

stop = False


def on_signal(*_):
    global stop
    stop = True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", required=True)
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--theta0-deg", type=float, default=2.0)
    ap.add_argument("--mass-kg", type=float, default=76.0)
    ap.add_argument("--inertia-kg-m2", type=float, default=66.0)
    ap.add_argument("--com-height-m", type=float, default=0.87)
    ap.add_argument("--out", default=None, help="directory for external_plant.json / .csv")
    ap.add_argument("--wrong-layout", action="store_true", help="speak protocol v1 (a 128-byte stance.v1.Measurement): refused by a v2 loop (protocol test)")
    ap.add_argument("--peer-timeout", type=float, default=30.0)
    ap.add_argument("--torque-sign", type=float, default=1.0, help="-1: a plant wired backwards, turning the body against the torque (protocol test)")
    ap.add_argument("--ignore-every", type=int, default=0, help="treat the answer to every N-th tick as late (a deadline miss; protocol test)")
    a = ap.parse_args()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    iox2.set_log_level(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new(f"python-plant-{a.instance}")).create(iox2.ServiceType.Ipc)
    measurement_type = sp.Measurement
    if a.wrong_layout:
        import ctypes

        class WrongMeasurement(ctypes.Structure):
            _fields_ = [
                ("seq", ctypes.c_uint64),
                ("t_sample_ns", ctypes.c_uint64),
                ("t_publish_ns", ctypes.c_uint64),
                ("n_states", ctypes.c_uint32),
                ("n_inputs", ctypes.c_uint32),
                ("y", ctypes.c_double * sp.MAX_STATES),
                ("applied_torque_nm", ctypes.c_double * sp.MAX_INPUTS),
            ]

            @staticmethod
            def type_name() -> str:
                return "stance.v1.Measurement"

        measurement_type = WrongMeasurement
    meas, meas_event = sp.open_channel(iox2, node, a.instance, "measurement", measurement_type)
    torque, _ = sp.open_channel(iox2, node, a.instance, "torque", sp.Torque)
    publisher = meas.publisher_builder().create()
    notifier = meas_event.notifier_builder().create()
    subscriber = torque.subscriber_builder().buffer_size(4).create()

    # Wait for the estimator (a measurement subscriber) and a controller (a torque publisher).
    t_wait = time.monotonic()
    def peers_ready():
        subs = sp.value(sp.value(meas.dynamic_config).number_of_subscribers)
        pubs = sp.value(sp.value(torque.dynamic_config).number_of_publishers)
        return subs >= 1 and pubs >= 1

    while not peers_ready():
        if stop or time.monotonic() - t_wait > a.peer_timeout:
            print(f"plant.py: no estimator and controller on instance {a.instance}", file=sys.stderr)
            return 1
        time.sleep(0.005)

    m, I0, L, g = a.mass_kg, a.inertia_kg_m2, a.com_height_m, 9.8
    dt = 1.0 / a.rate_hz
    dt_ns = round(dt * 1e9)
    n = round(a.duration * a.rate_hz)
    substeps = max(1, math.ceil(dt / 1e-3))
    theta, omega = math.radians(a.theta0_deg), 0.0
    u = 0.0
    misses = answered = 0
    rows = []
    t0 = time.monotonic_ns() + 20_000_000

    def f(th, w, tau):
        return w, (m * g * L * math.sin(th) + a.torque_sign * tau) / I0

    for k in range(n):
        if stop:
            break
        deadline = t0 + k * dt_ns
        now = time.monotonic_ns()
        if deadline > now:
            time.sleep((deadline - now) / 1e9)
        if k > 0:
            got = None
            while True:
                s = subscriber.receive()
                if s is None:
                    break
                t = s.payload().contents
                if t.seq == k - 1 and t.n_inputs == 1 and math.isfinite(t.torque_nm[0]):
                    got = t.torque_nm[0]
            if a.ignore_every and k % a.ignore_every == 0:
                got = None
            if got is None:
                misses += 1
            else:
                answered += 1
                u = got
        answered_seq = k - 1 if k > 0 and got is not None else sp.NO_ANSWER
        sample = publisher.loan_uninit()
        msg = measurement_type()
        msg.seq = k
        msg.t_sample_ns = deadline
        msg.n_states, msg.n_inputs = 2, 1
        msg.applied_torque_nm[0] = u
        if not a.wrong_layout:
            msg.answered_seq = answered_seq
        msg.y[0], msg.y[1] = theta, omega
        msg.t_publish_ns = time.monotonic_ns()
        sample = sample.write_payload(msg)
        sample.send()
        notifier.notify_with_custom_event_id(iox2.EventId.new(sp.SAMPLE_EVENT))
        rows.append((k * dt, theta, omega, u))
        h = dt / substeps
        for _ in range(substeps):
            k1 = f(theta, omega, u)
            k2 = f(theta + h / 2 * k1[0], omega + h / 2 * k1[1], u)
            k3 = f(theta + h / 2 * k2[0], omega + h / 2 * k2[1], u)
            k4 = f(theta + h * k3[0], omega + h * k3[1], u)
            theta += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            omega += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])

    # The end of the run (event 3), after the last measurement: the launcher ends the run on
    # it at once (and across a tunnel it is the only sign of the end).
    notifier.notify_with_custom_event_id(iox2.EventId.new(sp.END_EVENT))
    ticks = len(rows)
    stats = {"ticks": ticks, "answered": answered, "deadline_misses": misses, "rate_hz": a.rate_hz, "max_abs_theta_rad": max((abs(r[1]) for r in rows), default=0.0)}
    print(f"plant.py: {ticks} ticks, {answered} answered, {misses} deadline misses", file=sys.stderr)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "external_plant.json"), "w") as fh:
            json.dump(stats, fh, indent=2)
        with open(os.path.join(a.out, "external_plant.csv"), "w") as fh:
            fh.write("t_s,theta_rad,theta_rate_rad_s,applied_torque_nm\n")
            for r in rows:
                fh.write(",".join(repr(v) for v in r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
