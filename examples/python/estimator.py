#!/usr/bin/env python3
"""An external estimator for stance: passes each measurement on as the estimate
(x_control = x_now = y, no filter, no delay prediction), replacing the Rust estimator. Good
for a scenario with exact, undelayed measurements (chapter 4's SIP). Answers every
measurement with an estimate of the same seq, counts the deadline misses the measurements
report (`answered_seq`, since protocol v2). Talks only docs/protocol.md. Stops on SIGINT / SIGTERM.

    python estimator.py --instance lab [--out DIR]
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
    ap.add_argument("--out", default=None, help="directory for external_estimator.json")
    a = ap.parse_args()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    iox2.set_log_level(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new(f"python-estimator-{a.instance}")).create(iox2.ServiceType.Ipc)
    est, est_event = sp.open_channel(iox2, node, a.instance, "estimate", sp.Estimate)
    meas, meas_event = sp.open_channel(iox2, node, a.instance, "measurement", sp.Measurement)
    # Publisher first, the measurement subscriber last: the plant starts the clock once a
    # measurement subscriber exists (docs/protocol.md, start-up).
    publisher = est.publisher_builder().create()
    notifier = est_event.notifier_builder().create()
    listener = meas_event.listener_builder().create()
    subscriber = meas.subscriber_builder().buffer_size(4).create()
    answered = rejected = reported_misses = 0
    last_seq = -1
    while not stop:
        try:
            listener.timed_wait(iox2.Duration.from_millis(100))
        except iox2.ListenerWaitError:
            continue
        while True:
            s = subscriber.receive()
            if s is None:
                break
            m = s.payload().contents
            n = m.n_states
            if not 0 < n <= sp.MAX_STATES or m.seq <= last_seq or not all(math.isfinite(m.y[i]) for i in range(n)):
                rejected += 1
                continue
            last_seq = m.seq
            if m.seq > 0 and m.answered_seq != m.seq - 1:
                reported_misses += 1
            t0 = time.monotonic_ns()
            msg = sp.Estimate()
            msg.seq, msg.t_sample_ns, msg.n_states = m.seq, m.t_sample_ns, n
            for i in range(n):
                msg.x_control[i] = m.y[i]
                msg.x_now[i] = m.y[i]
            msg.compute_ns = time.monotonic_ns() - t0
            msg.command_seq = sp.NO_COMMAND  # takes no torques: no efference copy
            msg.updates, msg.update_mask = 1, 1  # answers every measurement it takes
            msg.t_publish_ns = time.monotonic_ns()
            sample = publisher.loan_uninit()
            sample = sample.write_payload(msg)
            sample.send()
            notifier.notify_with_custom_event_id(iox2.EventId.new(sp.SAMPLE_EVENT))
            answered += 1
    print(f"estimator.py: {answered} estimates, {rejected} measurements refused, {reported_misses} misses reported", file=sys.stderr)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "external_estimator.json"), "w") as fh:
            json.dump({"answered": answered, "rejected": rejected, "reported_misses": reported_misses}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
