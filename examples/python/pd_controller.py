#!/usr/bin/env python3
"""An external controller for stance: a PD law on the estimate, u = -(kp θ + kd θ̇), replacing
the Rust controller. Answers the newest estimate with a torque of the same seq. Talks only
docs/protocol.md. Stops on SIGINT / SIGTERM.

    python pd_controller.py --instance lab [--kp 1300] [--kd 350] [--out DIR]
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
    ap.add_argument("--kp", type=float, default=1300.0, help="N*m/rad (about 2 m g L for Peterka's body)")
    ap.add_argument("--kd", type=float, default=350.0, help="N*m*s/rad")
    ap.add_argument("--out", default=None, help="directory for external_controller.json")
    a = ap.parse_args()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    iox2.set_log_level(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new(f"python-controller-{a.instance}")).create(iox2.ServiceType.Ipc)
    est, est_event = sp.open_channel(iox2, node, a.instance, "estimate", sp.Estimate)
    torque, torque_event = sp.open_channel(iox2, node, a.instance, "torque", sp.Torque)
    subscriber = est.subscriber_builder().buffer_size(4).create()
    listener = est_event.listener_builder().create()
    publisher = torque.publisher_builder().create()
    notifier = torque_event.notifier_builder().create()
    answered = rejected = 0
    last_seq = -1
    while not stop:
        try:
            listener.timed_wait(iox2.Duration.from_millis(100))
        except iox2.ListenerWaitError:
            # A signal ended the wait: the stop flag says whether to go on.
            continue
        newest = None
        while True:
            s = subscriber.receive()
            if s is None:
                break
            e = s.payload().contents
            if e.n_states != 2 or not all(math.isfinite(e.x_control[i]) for i in range(2)) or e.seq <= last_seq:
                rejected += 1
                continue
            last_seq = e.seq
            newest = (e.seq, e.t_sample_ns, e.x_control[0], e.x_control[1])
        if newest is None:
            continue
        seq, t_sample, th, w = newest
        t0 = time.monotonic_ns()
        u = -(a.kp * th + a.kd * w)
        msg = sp.Torque()
        msg.seq, msg.t_sample_ns, msg.n_inputs, msg.status = seq, t_sample, 1, 0
        msg.torque_nm[0] = u
        msg.solve_ns = time.monotonic_ns() - t0
        msg.objective = float("nan")
        msg.t_publish_ns = time.monotonic_ns()
        sample = publisher.loan_uninit()
        sample = sample.write_payload(msg)
        sample.send()
        notifier.notify_with_custom_event_id(iox2.EventId.new(sp.SAMPLE_EVENT))
        answered += 1
    print(f"pd_controller.py: {answered} torques, {rejected} estimates refused", file=sys.stderr)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "external_controller.json"), "w") as fh:
            json.dump({"answered": answered, "rejected": rejected}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
