#!/usr/bin/env python3
"""An external plant for stance simulated by MuJoCo (PyPI `mujoco`): the ankle-hip body of
chapters 6-7 standing on a foot that rests on the ground, built as MJCF from the scenario's
parameters, with motors at ankle and hip. It owns the clock like examples/python/plant.py:
ticks on absolute deadlines t_k = t_0 + k*dt, publishes measurement k at t_k, applies the
torque answering tick k-1 over [t_k, t_k+1) (the last one after a miss, zero at tick 0), and
reports the COP from MuJoCo's contact forces. Talks only docs/protocol.md.

The body comes from `stance model SCENARIO --json` (parameters in SI, dt_s); the noise from
the scenario's [noise] (the run directory's scenario.toml):

    stance model scenarios/ankle-hip-cop-transient.toml --json > model.json
    python mujoco_plant.py --model model.json --scenario scenarios/ankle-hip-cop-transient.toml \\
        --instance lab [--duration 10] [--out DIR]
    python mujoco_plant.py --model model.json --linearize   # A, B of the upright body, JSON

Conventions (docs/protocol.md): x forward, z up; hinges about +y, so a positive angle leans
forward; q1 is the leg's angle over the foot, q2 the trunk's relative to the leg; a positive
motor torque turns the distal segment toward positive angle.

The foot: ankle height and foot COM from the model's parameters (chapter 7); its length is
the thesis's L0 = 0.152 L (Winter's foot length, heel to toe), the ankle a quarter of it
ahead of the heel (Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Table
4.1's foot segment; the thesis gives no heel): heel 0.038 L behind the ankle, toe 0.114 L
ahead of it.
"""

import argparse
import json
import math
import os
import signal
import sys
import time
import tomllib

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

FOOT_FRACTION = 0.152  # of the body height L: the thesis's L0, the foot's length
HEEL_FRACTION = 0.25 * FOOT_FRACTION   # of L: heel behind the ankle (a choice, see above)
TOE_FRACTION = FOOT_FRACTION - HEEL_FRACTION
FOOT_WIDTH_M = 0.10
SUBSTEP_S = 0.001      # MuJoCo timestep

stop = False


def on_signal(*_):
    global stop
    stop = True


def body_height(p):
    """L from the parameters: the leg length is 0.53 L (chapter 7's fraction) unless given."""
    return p.get("body_height_m", p["leg_length_m"] / 0.53)


def mjcf(p, foot_fixed, integrator="implicitfast", timestep=SUBSTEP_S):
    """The MJCF of the ankle-hip body; with `foot_fixed` the ankle sits on the world (the model
    stance linearises), otherwise the foot is a free body on a ground plane."""
    g = p["gravity_m_s2"]
    ha = p.get("ankle_height_m", 0.0)
    L = body_height(p)
    toe, heel = TOE_FRACTION * L, HEEL_FRACTION * L
    m0 = p.get("foot_mass_kg", 0.0)
    x0 = p.get("foot_com_forward_m", 0.0)
    m1, k1, l1, i1 = p["leg_mass_kg"], p["leg_com_height_m"], p["leg_length_m"], p["leg_inertia_kg_m2"]
    m2, k2, i2 = p["trunk_mass_kg"], p["trunk_com_over_hip_m"], p["trunk_inertia_kg_m2"]
    # Planar motion about y: only Iyy matters; the other principal moments are kept equal so
    # the inertia is valid. Segments carry no geoms (their inertia is given), so only the foot
    # touches the ground.
    body = f"""
        <body name="leg" pos="0 0 {ha}">
          <joint name="ankle" type="hinge" axis="0 1 0" armature="0" damping="0"/>
          <inertial pos="0 0 {k1}" mass="{m1}" diaginertia="{i1} {i1} {i1}"/>
          <body name="trunk" pos="0 0 {l1}">
            <joint name="hip" type="hinge" axis="0 1 0" armature="0" damping="0"/>
            <inertial pos="0 0 {k2}" mass="{m2}" diaginertia="{i2} {i2} {i2}"/>
          </body>
        </body>"""
    if foot_fixed:
        world = body
    else:
        cx, hx = (toe - heel) / 2, (toe + heel) / 2
        foot_mass = max(m0, 0.1)
        world = f"""
    <geom name="ground" type="plane" size="5 5 0.1" friction="1 0.005 0.0001"/>
    <body name="foot" pos="0 0 0">
      <freejoint name="foot_free"/>
      <inertial pos="{x0} 0 {ha / 2}" mass="{foot_mass}" diaginertia="0.005 0.005 0.005"/>
      <geom name="sole" type="box" pos="{cx} 0 {ha / 2}" size="{hx} {FOOT_WIDTH_M / 2} {ha / 2}"
            friction="1 0.005 0.0001" solref="0.002 1"/>{body}
    </body>"""
    return f"""<mujoco model="stance-ankle-hip">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep}" gravity="0 0 {-g}" integrator="{integrator}"/>
  <worldbody>{world}
  </worldbody>
  <actuator>
    <motor name="ankle_motor" joint="ankle" gear="1" ctrllimited="false"/>
    <motor name="hip_motor" joint="hip" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>"""


def linearize(p, dt):
    """Discrete A, B over dt of the upright body with the foot fixed, from MuJoCo's own
    finite-difference transition matrices (mjd_transitionFD, centred) over one 0.1 ms
    semi-implicit Euler step (mjd_transitionFD does not take RK4), composed over the
    dt / 0.1 ms steps of a zero-order-held input (first-order accurate: ~1e-4 relative)."""
    m = mujoco.MjModel.from_xml_string(mjcf(p, foot_fixed=True, integrator="Euler", timestep=1e-4))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    nx = 2 * m.nv
    a = np.zeros((nx, nx))
    b = np.zeros((nx, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, a, b, None, None)
    steps = round(dt / m.opt.timestep)
    if abs(steps * m.opt.timestep - dt) > 1e-9 * dt:
        raise SystemExit(f"dt_s {dt} is not a multiple of the MuJoCo timestep {m.opt.timestep}")
    ad = np.eye(nx)
    bd = np.zeros((nx, m.nu))
    for _ in range(steps):
        bd = a @ bd + b
        ad = a @ ad
    # MuJoCo's state is [qpos (ankle, hip), qvel (ankle, hip)]: stance's order.
    return ad, bd


class Body:
    """The free-standing body: torques in, joint angles and rates, COP, foot pitch out."""

    def __init__(self, p, x0):
        self.m = mujoco.MjModel.from_xml_string(mjcf(p, foot_fixed=False))
        self.d = mujoco.MjData(self.m)
        self.ankle = self.m.joint("ankle").qposadr[0]
        self.hip = self.m.joint("hip").qposadr[0]
        self.ankle_v = self.m.joint("ankle").dofadr[0]
        self.hip_v = self.m.joint("hip").dofadr[0]
        self.foot = self.m.body("foot").id
        self.foot_v = self.m.joint("foot_free").dofadr[0]
        self.sole = self.m.geom("sole").id
        self.d.qpos[self.ankle], self.d.qpos[self.hip] = x0[0], x0[1]
        self.d.qvel[self.ankle_v], self.d.qvel[self.hip_v] = x0[2], x0[3]
        mujoco.mj_forward(self.m, self.d)
        # Let the foot settle on the ground with the joints held.
        q = self.d.qpos.copy()
        for _ in range(200):
            self.d.qpos[self.ankle], self.d.qpos[self.hip] = q[self.ankle], q[self.hip]
            self.d.qvel[self.ankle_v] = self.d.qvel[self.hip_v] = 0.0
            mujoco.mj_step(self.m, self.d)
        self.d.qvel[self.ankle_v], self.d.qvel[self.hip_v] = x0[2], x0[3]
        self.substeps = None

    def state(self):
        """[q1, q2, q1', q2'] as stance's model means them: q1 the leg's lean from vertical
        (the ankle angle plus the foot's pitch, which the contact's compliance makes ~1e-3
        rad: a bias the COP controller, which does not weigh angles, would drift on), q2
        the trunk's angle relative to the leg."""
        d = self.d
        foot_rate = d.qvel[self.foot_v + 4]  # free joint: angular velocity about the body's y
        return [
            d.qpos[self.ankle] + self.foot_pitch(),
            d.qpos[self.hip],
            d.qvel[self.ankle_v] + foot_rate,
            d.qvel[self.hip_v],
        ]

    def step(self, tau, dt):
        self.d.ctrl[0], self.d.ctrl[1] = tau[0], tau[1]
        for _ in range(round(dt / self.m.opt.timestep)):
            mujoco.mj_step(self.m, self.d)

    def foot_pitch(self):
        """The sole's rotation about y, rad (0: flat)."""
        r = self.d.xmat[self.foot].reshape(3, 3)
        return math.atan2(r[0, 2], r[2, 2])

    def ground_contact(self):
        """(COP x ahead of the ankle's ground projection, m; vertical force, N; contacts)."""
        f6 = np.zeros(6)
        fz_sum = moment = 0.0
        n = 0
        for i in range(self.d.ncon):
            c = self.d.contact[i]
            if self.sole not in (c.geom1, c.geom2):
                continue
            mujoco.mj_contactForce(self.m, self.d, i, f6)
            frame = np.array(c.frame).reshape(3, 3)
            f_world = frame.T @ f6[:3]
            fz = abs(f_world[2])
            fz_sum += fz
            moment += fz * c.pos[0]
            n += 1
        ankle_x = self.d.xpos[self.m.body("leg").id][0]
        cop = moment / fz_sum - ankle_x if fz_sum > 0 else float("nan")
        return cop, fz_sum, n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="`stance model SCENARIO --json` output")
    ap.add_argument("--linearize", action="store_true", help="print the discrete A, B (JSON) and exit")
    ap.add_argument("--scenario", help="the scenario TOML (initial state, noise, seed)")
    ap.add_argument("--instance")
    ap.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    ap.add_argument("--out", default=None, help="directory for mujoco_plant.json / .csv")
    ap.add_argument("--peer-timeout", type=float, default=30.0)
    a = ap.parse_args()
    with open(a.model) as fh:
        model = json.load(fh)
    p, dt = model["parameters"], model["dt_s"]
    if model["model"] not in ("ankle_hip", "ankle_hip_foot"):
        raise SystemExit(f"mujoco_plant.py: the model is {model['model']}; this plant is the ankle-hip body")
    if a.linearize:
        ad, bd = linearize(p, dt)
        print(json.dumps({"a": ad.tolist(), "b": bd.tolist(), "dt_s": dt}))
        return 0
    if not a.scenario or not a.instance:
        raise SystemExit("mujoco_plant.py: --scenario and --instance are needed to run the loop")
    with open(a.scenario, "rb") as fh:
        sc = tomllib.load(fh)
    return run_loop(a, p, dt, sc)


def run_loop(a, p, dt, sc) -> int:
    import iceoryx2 as iox2
    import stance_protocol as sp

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    init = sc.get("initial", {})
    x0 = init.get("state") or [math.radians(v) for v in init.get("state_deg", [0, 0, 0, 0])]
    noise = sc.get("noise", {})
    w_std = noise.get("process_torque_std_nm", [0.0, 0.0])
    v_std = noise.get("measurement_std", [0.0] * 4)
    rng = np.random.default_rng(sc.get("seed", 0))
    duration = a.duration if a.duration is not None else sc["duration_s"]
    body = Body(p, x0)

    iox2.set_log_level(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new(f"mujoco-plant-{a.instance}")).create(iox2.ServiceType.Ipc)
    meas, meas_event = sp.open_channel(iox2, node, a.instance, "measurement", sp.Measurement)
    torque, _ = sp.open_channel(iox2, node, a.instance, "torque", sp.Torque)
    publisher = meas.publisher_builder().create()
    notifier = meas_event.notifier_builder().create()
    subscriber = torque.subscriber_builder().buffer_size(4).create()
    t_wait = time.monotonic()
    while not (sp.value(sp.value(meas.dynamic_config).number_of_subscribers) >= 1
               and sp.value(sp.value(torque.dynamic_config).number_of_publishers) >= 1):
        if stop or time.monotonic() - t_wait > a.peer_timeout:
            print(f"mujoco_plant.py: no estimator and controller on instance {a.instance}", file=sys.stderr)
            return 1
        time.sleep(0.005)

    dt_ns = round(dt * 1e9)
    n = round(duration / dt)
    u = [0.0, 0.0]
    misses = answered = 0
    rows = []
    t0 = time.monotonic_ns() + 20_000_000
    for k in range(n):
        if stop:
            break
        deadline = t0 + k * dt_ns
        now = time.monotonic_ns()
        if deadline > now:
            time.sleep((deadline - now) / 1e9)
        got = None
        if k > 0:
            while True:
                s = subscriber.receive()
                if s is None:
                    break
                t = s.payload().contents
                if t.seq == k - 1 and t.n_inputs == 2 and all(math.isfinite(t.torque_nm[i]) for i in range(2)):
                    got = [t.torque_nm[0], t.torque_nm[1]]
            if got is None:
                misses += 1
            else:
                answered += 1
                u = got
        x = body.state()
        cop, fz, ncon = body.ground_contact()
        msg = sp.Measurement()
        msg.seq, msg.t_sample_ns, msg.n_states, msg.n_inputs = k, deadline, 4, 2
        for i in range(4):
            msg.y[i] = x[i] + v_std[i] * rng.standard_normal()
        msg.applied_torque_nm[0], msg.applied_torque_nm[1] = u
        msg.answered_seq = k - 1 if got is not None else sp.NO_ANSWER
        msg.t_publish_ns = time.monotonic_ns()
        sample = publisher.loan_uninit()
        sample = sample.write_payload(msg)
        sample.send()
        notifier.notify_with_custom_event_id(iox2.EventId.new(sp.SAMPLE_EVENT))
        rows.append((k * dt, *x, u[0], u[1], cop, fz, ncon, body.foot_pitch()))
        w = [w_std[i] * rng.standard_normal() for i in range(2)]
        body.step([u[0] + w[0], u[1] + w[1]], dt)

    # The end of the run (event 3), after the last measurement: the launcher ends the run on
    # it at once (and across a tunnel it is the only sign of the end).
    notifier.notify_with_custom_event_id(iox2.EventId.new(sp.END_EVENT))
    L = body_height(p)
    stats = {
        "ticks": len(rows),
        "answered": answered,
        "deadline_misses": misses,
        "max_abs_angle_rad": max((max(abs(r[1]), abs(r[2])) for r in rows), default=0.0),
        "max_abs_foot_pitch_rad": max((abs(r[-1]) for r in rows), default=0.0),
        "min_contacts": min((r[-2] for r in rows), default=0),
        "cop_range_m": [min(r[7] for r in rows), max(r[7] for r in rows)] if rows else None,
        "foot_m": [-HEEL_FRACTION * L, TOE_FRACTION * L],
    }
    print(f"mujoco_plant.py: {len(rows)} ticks, {answered} answered, {misses} deadline misses", file=sys.stderr)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        with open(os.path.join(a.out, "mujoco_plant.json"), "w") as fh:
            json.dump(stats, fh, indent=2)
        with open(os.path.join(a.out, "mujoco_plant.csv"), "w") as fh:
            fh.write("t_s,q1_rad,q2_rad,q1_rate_rad_s,q2_rate_rad_s,u_ankle_nm,u_hip_nm,cop_m,f_v_n,contacts,foot_pitch_rad\n")
            for r in rows:
                fh.write(",".join(repr(float(v)) for v in r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
