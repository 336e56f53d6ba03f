#!/usr/bin/env python3
"""An external controller for stance through the C library (libstance_peer.so) with Python's
ctypes: no iceoryx2 package, no service settings, no type names. A PD law on the estimate,
u = -(kp θ + kd θ̇), in place of stance's controller. It answers the newest estimate on each
wake and stops on SIGINT / SIGTERM or when the estimator's publisher has gone.

    cargo build --release -p stance-peer
    python examples/ctypes/pd_controller.py --instance lab [--lib target/release/libstance_peer.so]
    stance run scenarios/sip-2-2-transient.toml --external controller --instance lab
"""

import argparse
import ctypes
import math
import os
import signal
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
from stance_protocol import Estimate, Torque  # noqa: E402  (the payloads as ctypes structures)

STANCE_OK, STANCE_TIMEOUT, STANCE_EMPTY, STANCE_END, STANCE_INTERRUPTED = 0, 1, 2, 3, 4
STANCE_CONTROLLER = 2
STANCE_ESTIMATE = 1
STANCE_PROTOCOL_VERSION = 3

stop = False


def on_signal(*_):
    global stop
    stop = True


def load(path):
    lib = ctypes.CDLL(path)
    p = ctypes.c_void_p
    lib.stance_protocol_version.restype = ctypes.c_uint32
    lib.stance_last_error.restype = ctypes.c_char_p
    lib.stance_monotonic_ns.restype = ctypes.c_uint64
    lib.stance_peer_open.argtypes = [ctypes.c_uint32, ctypes.c_char_p, ctypes.c_uint32, ctypes.POINTER(p)]
    lib.stance_peer_close.argtypes = [p]
    lib.stance_peer_wait.argtypes = [p, ctypes.c_uint32, ctypes.c_uint64]
    lib.stance_peer_take_newest_estimate.argtypes = [p, ctypes.POINTER(Estimate)]
    lib.stance_peer_publish_torque.argtypes = [p, ctypes.POINTER(Torque)]
    lib.stance_peer_publishers.argtypes = [p, ctypes.c_uint32]
    lib.stance_peer_publishers.restype = ctypes.c_int64
    for f in ("stance_peer_open", "stance_peer_wait", "stance_peer_take_newest_estimate", "stance_peer_publish_torque"):
        getattr(lib, f).restype = ctypes.c_int32
    return lib


def main() -> int:
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", required=True)
    ap.add_argument("--lib", default=os.path.join(root, "target", "release", "libstance_peer.so"))
    ap.add_argument("--kp", type=float, default=1300.0, help="N*m/rad (about 2 m g L for Peterka's body)")
    ap.add_argument("--kd", type=float, default=350.0, help="N*m*s/rad")
    ap.add_argument("--out", default=None, help="directory for external_controller.json")
    a = ap.parse_args()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    lib = load(a.lib)
    if lib.stance_protocol_version() != STANCE_PROTOCOL_VERSION:
        print(f"pd_controller.py: {a.lib} speaks protocol {lib.stance_protocol_version()}, this script {STANCE_PROTOCOL_VERSION}", file=sys.stderr)
        return 1
    peer = ctypes.c_void_p()
    r = lib.stance_peer_open(STANCE_CONTROLLER, a.instance.encode(), STANCE_PROTOCOL_VERSION, ctypes.byref(peer))
    if r != STANCE_OK:
        print(f"pd_controller.py: {lib.stance_last_error().decode()}", file=sys.stderr)
        return 1
    answered, seen_estimator = 0, False
    e = Estimate()
    try:
        while not stop:
            r = lib.stance_peer_wait(peer, STANCE_ESTIMATE, lib.stance_monotonic_ns() + 100_000_000)
            if r < 0:
                print(f"pd_controller.py: {lib.stance_last_error().decode()}", file=sys.stderr)
                return 1
            publishers = lib.stance_peer_publishers(peer, STANCE_ESTIMATE)
            seen_estimator |= publishers > 0
            if seen_estimator and publishers == 0:
                break  # the estimator has gone: the run is over
            if r != STANCE_OK or lib.stance_peer_take_newest_estimate(peer, ctypes.byref(e)) != STANCE_OK:
                continue
            th, w = e.x_control[0], e.x_control[1]
            t = Torque()
            t.seq, t.t_sample_ns, t.n_inputs, t.status = e.seq, e.t_sample_ns, 1, 0
            t.torque_nm[0] = -(a.kp * th + a.kd * w)
            t.objective = math.nan
            if lib.stance_peer_publish_torque(peer, ctypes.byref(t)) != STANCE_OK:
                print(f"pd_controller.py: {lib.stance_last_error().decode()}", file=sys.stderr)
                return 1
            answered += 1
    finally:
        lib.stance_peer_close(peer)
    print(f"pd_controller.py: {answered} estimates answered", file=sys.stderr)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "external_controller.json"), "w") as fh:
            fh.write(f'{{"answered": {answered}, "library": "{os.path.basename(a.lib)}"}}\n')
    return 0


if __name__ == "__main__":
    sys.exit(main())
