#!/usr/bin/env python3
"""Writes one scenario per experiment of the dissertation (chapters 4-7) into this folder.

The scenarios are committed; this script is how they were made (run it from anywhere:
`python3 scenarios/thesis/generate.py`). Every choice the thesis leaves open is written into
the header comment of each file. Units: SI everywhere; cost scales state the unit a weight
refers to (erratum 3).
"""
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))
DEG = math.pi / 180.0

# Chapter 4-5 body (Tables 4.1 / 5.1): M = 76 kg, I0 = 66 kg m^2, L = 0.87 m, g = 9.8.
M, I0, L, G = 76.0, 66.0, 0.87, 9.8
U_REF = M * G * L * DEG  # gravity torque of a 1 degree lean, N*m
MGL = M * G * L  # N*m/rad

SIP_UNITS = f"""#
# Units (erratum 3), the same in every chapter 4-5 scenario: the cost is
# p (x1 / 1 deg)^(2m) + q (x2 / (1 deg/s))^(2n) + (u / u_ref)^2 with u_ref = M g L pi/180 =
# {U_REF:.4f} N*m, the gravity torque of a 1 deg lean; "noise level e" is a disturbance torque
# of e * u_ref standard deviation, drawn once per sample and held over it. The thesis's own
# energy numbers are in units it does not state: only orderings compare (erratum 12)."""

SIP_BODY = f"""
[body]
model = "sip"
mass_kg = {M}
inertia_kg_m2 = {I0}
com_height_m = {L}
gravity_m_s2 = {G}
"""


NO_TORQUE_LIMIT = """
# The thesis's experiments limit no joint torque (some restorations need more than a person
# has: chapter 6's ankle strategy peaks near 2 kN*m), so stance's default limit (250 N*m per
# joint) is lifted here to reproduce them as the thesis ran them.
[plant]
torque_limit_nm = [{}]
"""


def write(name, text):
    n_inputs = 1 if 'model = "sip"' in text else 2
    text = text.rstrip("\n") + "\n" + NO_TORQUE_LIMIT.format(", ".join(["inf"] * n_inputs))
    with open(os.path.join(HERE, name + ".toml"), "w") as f:
        f.write(text.lstrip())


def sip_cost(p, m, q, n):
    return f"""
[[cost]]   # p x1^(2m)
kind = "state"
index = 0
weight = {p}
power = {2 * m}
scale = {DEG!r}
[[cost]]   # q x2^(2n)
kind = "state"
index = 1
weight = {q}
power = {2 * n}
scale = {DEG!r}
[[cost]]   # u^2
kind = "input"
index = 0
weight = 1.0
power = 2
scale = {U_REF!r}
"""


def lqr_weights(p, q):
    # The quadratic cost p (x1/deg)^2 + q (x2/(deg/s))^2 + (u/u_ref)^2 in SI.
    return f"""
[controller.lqr]   # p (x1/1 deg)^2 + q (x2/(1 deg/s))^2 + (u/u_ref)^2, in SI
state_weights = [{p / DEG**2!r}, {q / DEG**2!r}]
input_weights = [{1.0 / U_REF**2!r}]
"""


# ---------------------------------------------------------------- chapter 4 (Tables 4.2-4.5)
for m, n in [(1, 1), (1, 2), (2, 1), (2, 2)]:
    tag = f"{m}{n}"
    common = f"""dt_s = 0.02          # Table 4.3: 1/50 s
duration_s = 20.0    # Table 4.3
seed = 1             # the same noise sequence for every [m, n] (Tables 4.4-4.5 compare them)
{SIP_BODY}
[controller]
kind = "mpc"
horizon = 20         # Table 4.2: N^h
max_iterations = 20  # Table 4.2: N^i
{sip_cost(0.1, m, 0.5, n)}"""
    write(
        f"ch4-sip-{tag}-transient",
        f"""
# Thesis §4.7.2, balance restoration, Tables 4.3-4.4 (Fig. 4.5): SIP under SHOC [m, n] =
# [{m}, {n}], p = 0.1, q = 0.5 (Table 4.2), from x = [+3 deg, +0.1 deg/s], noise level 0.1,
# 20 s at 50 Hz, full-state feedback (no delay, no measurement noise).
# The thesis closes the loop through an interpolated torque map (Fig. 4.4); stance solves
# the MPC problem live at every sample (`stance torque-map` draws the map itself).{SIP_UNITS}
name = "ch4-sip-{tag}-transient"
description = "SIP, SHOC [{m},{n}], restoration from 3 deg, noise 0.1 (thesis Tables 4.3-4.4)"
{common}
[initial]
state_deg = [3.0, 0.1]

[noise]
process_torque_std_nm = [{0.1 * U_REF!r}]
measurement_std = [0.0, 0.0]
""",
    )
    map_common = common.replace('kind = "mpc"', 'kind = "map"\nmap_coarsen = 2')
    write(
        f"ch4-sip-{tag}-transient-map",
        f"""
# Thesis §4.7.2, balance restoration as the thesis closed the loop: through the torque map of
# Fig. 4.4 (the first MPC torque solved on a grid of states, interpolated bilinearly), SHOC
# [m, n] = [{m}, {n}], otherwise identical to ch4-sip-{tag}-transient. The grid is Table 4.2's
# at every second point (0.1 deg x 0.01 deg/s, 101 x 301 solves at start-up); off the grid
# (|x1| > 5 deg or |x2| > 1.5 deg/s) the controller solves live.{SIP_UNITS}
name = "ch4-sip-{tag}-transient-map"
description = "SIP, SHOC [{m},{n}], restoration from 3 deg through the interpolated torque map (thesis §4.7)"
{map_common}
[initial]
state_deg = [3.0, 0.1]

[noise]
process_torque_std_nm = [{0.1 * U_REF!r}]
measurement_std = [0.0, 0.0]
""",
    )
    for eps in [0.1, 0.2, 0.3]:
        write(
            f"ch4-sip-{tag}-steady-{eps}",
            f"""
# Thesis §4.7.2, balance maintenance, Table 4.5 (Figs. 4.6-4.7): SIP under SHOC [m, n] =
# [{m}, {n}] from equilibrium, noise level {eps}; the same seed (so the same noise sequence up
# to its scale) for every [m, n] and level.{SIP_UNITS}
name = "ch4-sip-{tag}-steady-{eps}"
description = "SIP, SHOC [{m},{n}], maintenance from upright, noise {eps} (thesis Table 4.5)"
{common}
[initial]
state_deg = [0.0, 0.0]

[noise]
process_torque_std_nm = [{eps * U_REF!r}]
measurement_std = [0.0, 0.0]
""",
        )

# ---------------------------------------------------------------- chapter 5.2 (Tables 5.1-5.3)
for x0 in [0.1, 0.5, 2.0, 10.0]:
    for kind in ["sdhoc", "lqr"]:
        for delayed in [True, False]:
            tag = f"{x0:g}"
            suffix = "" if delayed else "-nodelay"
            name = f"ch5-{kind}-{tag}{suffix}"
            if kind == "sdhoc":
                ctl = f"""
[controller]
kind = "mpc"
horizon = 40         # Table 5.2: N
max_iterations = 20  # Table 5.2: i
{sip_cost(0.1, 2, 0.1, 2)}"""
            else:
                ctl = f"""
[controller]
kind = "lqr"
horizon = 40
{lqr_weights(0.1, 0.1)}"""
            delay = (
                """
[delay]   # one unit of delay at 50 Hz in each path (§5.2.1: the single unit delay model)
sensory_ms = 20.0
motor_ms = 20.0
"""
                if delayed
                else "\n# no [delay]: the same experiment without delay, for §5.2.1's comparison\n"
            )
            write(
                name,
                f"""
# Thesis §5.2.1, the single unit delay model, Tables 5.1-5.3 (Fig. 5.2): SIP under
# {"SDHOC [m, n] = [2, 2]" if kind == "sdhoc" else "LQR (infinite horizon, the quadratic cost of the same weights)"},
# p = q = 0.1 (Table 5.2), from [z1, z2] = [{x0:g} deg, {x0:g} deg/s], {"one sample (20 ms) of sensory and of motor delay" if delayed else "no delay"},
# perfect observation (no noise: the thesis lists none for this experiment), 20 s at 50 Hz.
# The thesis augments the state with the delayed input (z5, weight d5); stance predicts
# through the delay in the estimator instead, so the cost has no z5 term.{SIP_UNITS}
name = "{name}"
description = "SIP, {kind.upper()}, from [{x0:g} deg, {x0:g} deg/s], {"delay 20+20 ms" if delayed else "no delay"} (thesis Tables 5.2-5.3)"
dt_s = 0.02          # Table 5.1
duration_s = 20.0
seed = 1
{SIP_BODY}{ctl}
[initial]
state_deg = [{x0!r}, {x0!r}]
{delay}""",
            )

# ---------------------------------------------------------------- chapter 5.3 (Tables 5.4-5.7)
# Peterka's PID, "[kp, ki, kd] = [1.95, 0.25, 4.5] * delta normalized" (erratum 13): stance
# reads the gains as multiples of M g L: kp = 1.95 MgL /rad, ki = 0.25 MgL /(rad s), and
# kd = 4.5 delta MgL = 0.09 MgL s/rad would leave the delayed loop nearly undamped, so
# kd = 0.45 MgL s/rad (Peterka's normalised Kd is of that size); written down in the files.
PID = f"""
[controller.pid]   # Peterka's gains as multiples of M g L (erratum 13; see the header)
kp_nm_per_rad = [{1.95 * MGL!r}]
ki_nm_per_rad_s = [{0.25 * MGL!r}]
kd_nm_s_per_rad = [{0.45 * MGL!r}]
"""
for case, x0, table in [("restoration", (3.0, 0.5), "5.5"), ("maintenance", (0.01, 0.01), "5.6-5.7")]:
    for kind in ["sehoc", "lqg", "pid"]:
        if kind == "sehoc":
            ctl = f"""
[controller]
kind = "mpc"
horizon = 40
max_iterations = 20  # Table 5.4: i = 20
{sip_cost(10.0, 2, 10.0, 2)}"""
        elif kind == "lqg":
            ctl = f"""
[controller]
kind = "lqg"
horizon = 40
{lqr_weights(10.0, 10.0)}"""
        else:
            ctl = f"""
[controller]
kind = "pid"
horizon = 40
{PID}"""
        name = f"ch5-{kind}-{case}"
        law = {
            "sehoc": "SEHOC: MPC with m = 2, [p, q] = [10, 10], 20 iterations (Table 5.4)",
            "lqg": "LQG: the quadratic cost m = 1, [p, q] = [10, 10] (Table 5.4), infinite-horizon gain on the estimate",
            "pid": "Peterka's PID on the estimate (gains: see below)",
        }[kind]
        write(
            name,
            f"""
# Thesis §5.3.2, {case}, Tables 5.4 and {table} (Figs. 5.5-5.8): SIP with one sample (20 ms)
# of sensory and motor delay, Kalman estimation with delay prediction, under
# {law}
# from [{x0[0]} deg, {x0[1]} deg/s], noise Xi = Theta = 0.1: a disturbance torque of
# 0.1 u_ref and measurement noise of 0.1 deg and 0.1 deg/s; 20 s; the same seed for all three.
# PID gains (erratum 13): kp = 1.95 MgL, ki = 0.25 MgL /s, kd = 0.45 MgL s (MgL = {MGL:.2f} N*m/rad).{SIP_UNITS}
name = "{name}"
description = "SIP with delay and noise, {kind.upper()}, {case} (thesis Tables 5.4-5.7)"
dt_s = 0.02
duration_s = 20.0
seed = 3
{SIP_BODY}{ctl}
[initial]
state_deg = [{x0[0]!r}, {x0[1]!r}]

[noise]
process_torque_std_nm = [{0.1 * U_REF!r}]
measurement_std = [{0.1 * DEG!r}, {0.1 * DEG!r}]

[delay]
sensory_ms = 20.0
motor_ms = 20.0
""",
        )

# ---------------------------------------------------------------- chapter 6 (Tables 6.1-6.4)
H = 1.7
MGL6 = M * G * H  # torque unit of the ankle-hip costs, N*m
RATE = math.sqrt(G / H)  # 1 / beta, rad/s
AH_BODY = f"""
[body]
model = "ankle_hip"
mass_kg = {M}
height_m = {H}
gravity_m_s2 = {G}
leg_mass_fraction = {1 / 3!r}
trunk_mass_fraction = {2 / 3!r}
leg_com_fraction = 0.424
leg_length_fraction = 0.53
trunk_com_fraction = 0.47
leg_inertia_kg_m2 = 60.0
trunk_inertia_kg_m2 = 45.0
"""
AH_UNITS = f"""#
# Body: Table 6.1 (M = 76 kg, L = 1.7 m, I1 = 60, I2 = 45 kg m^2, delta = 0.1 s, N^d = 40,
# N^it = 30, 200 samples) with the chapter 6 segment fractions (m1 = M/3, m2 = 2M/3,
# k1 = 0.424 L, L1 = 0.53 L, L2 = 0.47 L; erratum 8).
# Units (erratum 3): the thesis's nondimensionalisation (§6.1, beta = sqrt(L/g)): angles in
# rad, angular velocities in units of sqrt(g/L) = {RATE:.5f} rad/s, torques in units of
# M g L = {MGL6:.2f} N*m. Tables 6.2-6.4 list q = 2 for the torques; stance uses power 2 on the
# torques (the r u^2 term that keeps every Newton step defined, erratum 5), quartic states.
# ||eps|| = e is a disturbance torque of e M g L per joint, ||psi|| = e measurement noise in
# rad and rad/s. The estimator's gain is the steady-state gain of the first noise level."""


def ah_cost(d):
    out = ""
    for i, w in enumerate(d[:4]):
        scale = "" if i < 2 else f"\nscale = {RATE!r}"
        out += f"""
[[cost]]   # d{i + 1} z{i + 1}^4
kind = "state"
index = {i}
weight = {w}
power = 4{scale}"""
    for j in range(2):
        out += f"""
[[cost]]   # d{5 + j} u{j + 1}^2
kind = "input"
index = {j}
weight = 1.0
power = 2
scale = {MGL6!r}"""
    return out + "\n"


for name, table, d, z0, what, step in [
    ("ch6-ankle-strategy", "6.2 (Figs. 6.3-6.4)", [80, 350, 100, 200],
     [math.pi / 8, math.pi / 800, math.pi / 16, math.pi / 1600], "ankle strategy: the ankle starts away from equilibrium", False),
    ("ch6-hip-strategy", "6.3 (Figs. 6.5-6.6)", [350, 80, 200, 100],
     [math.pi / 800, math.pi / 8, math.pi / 1600, math.pi / 16], "hip strategy: the hip starts away from equilibrium", False),
    ("ch6-coordination", "6.4 (Figs. 6.7-6.9)", [350, 350, 200, 200],
     [math.pi / 800, math.pi / 800, math.pi / 1600, math.pi / 1600],
     "ankle-hip coordination in balance maintenance: noise 0.01 for 10 s, then 0.1", True),
]:
    e = 0.01
    step_text = (
        f"""
[noise.step]   # Table 6.4: 0.1 for the remaining 10 s
at_s = 10.0
process_torque_std_nm = [{0.1 * MGL6!r}, {0.1 * MGL6!r}]
measurement_std = [0.1, 0.1, 0.1, 0.1]
"""
        if step
        else ""
    )
    write(
        name,
        f"""
# Thesis §6.3, {what}; Table {table}.{AH_UNITS}
name = "{name}"
description = "Ankle-hip, {what.split(':')[0]} (thesis Table {table.split(' ')[0]})"
dt_s = 0.1
duration_s = 20.0
seed = 1
{AH_BODY}
[controller]
kind = "mpc"
horizon = 40
max_iterations = 30
{ah_cost(d)}
[initial]
# z = [ankle, hip, ankle rate, hip rate] (rad, rad, rad/s, rad/s)
state = [{", ".join(repr(v) for v in z0)}]

[noise]
process_torque_std_nm = [{e * MGL6!r}, {e * MGL6!r}]
measurement_std = [{e}, {e}, {e}, {e}]
{step_text}""",
    )

# ---------------------------------------------------------------- chapter 7 (Tables 7.1-7.2)
COP_UNIT = M * G * 0.01  # ankle torque that moves the COP by 1 cm, N*m
for case, z1, table in [("transient", 0.0036547, "7.1 (Figs. 7.3-7.5)"), ("steady", 0.0, "7.2 (Figs. 7.6-7.9)")]:
    for e in [0.01, 0.1]:
        name = f"ch7-cop-{case}-{e}"
        write(
            name,
            f"""
# Thesis §7.2, COP control, {case} response, Table {table}, noise level {e}.
# Body: chapter 7 fractions (m0 = M/60, m1 = M/3, m2 = 13M/20, k1 = 0.424 L, L1 = 0.53 L,
# L2 = 0.47 L; erratum 8), inertias of Table 6.1, delta = 0.1 s, N^d = 40.
# Choices the thesis leaves open, written down here:
# * the COP is quartic (§7.3 calls the criterion quartic in the COP; (7.5)'s "m = 1" and its
#   quadratic discrete form disagree, erratum 11), measured in cm (scale 0.01 m);
# * torques in units of M g (1 cm) = {COP_UNIT:.3f} N*m, the ankle torque that moves the COP by
#   1 cm; angular velocities in deg/s;
# * the foot: ankle height 0.039 L and foot COM 0.03 L ahead of the ankle (Winter); no foot
#   angle;
# * {"the initial COP deviation of 0.5 cm is the lean whose static COP is 0.5 cm: z1 = 0.005 m / 1.3681 m = 0.0036547 rad" if z1 else "the initial COP is 0 cm (upright)"}; z3 = z4 = 0.001 rad/s;
# * ||eps|| = ||v|| = {e} in the units of the cost: a disturbance torque of {e} M g (1 cm) =
#   {e * COP_UNIT:.4f} N*m per joint and {e} deg (deg/s) of measurement noise. (In units of
#   M g L, as in chapter 6, the 0.1 level is a 127 N*m disturbance at 10 Hz and the body falls
#   within 1.4 s.)
name = "{name}"
description = "Ankle-hip with foot, quartic COP cost, {case}, noise {e} (thesis Table {table.split(' ')[0]})"
dt_s = 0.1
duration_s = 20.0
seed = 1

[body]
model = "ankle_hip"
mass_kg = {M}
height_m = {H}
gravity_m_s2 = {G}
leg_mass_fraction = {1 / 3!r}
trunk_mass_fraction = 0.65
leg_com_fraction = 0.424
leg_length_fraction = 0.53
trunk_com_fraction = 0.47
leg_inertia_kg_m2 = 60.0
trunk_inertia_kg_m2 = 45.0

[body.foot]
mass_fraction = {1 / 60!r}
ankle_height_fraction = 0.039
com_forward_fraction = 0.03

[controller]
kind = "mpc"
horizon = 40
max_iterations = 30

[[cost]]   # d1 l_cop^4
kind = "cop"
weight = 100.0
power = 4
scale = 0.01
[[cost]]   # d2 z3^2
kind = "state"
index = 2
weight = 100.0
power = 2
scale = {DEG!r}
[[cost]]   # d3 z4^2
kind = "state"
index = 3
weight = 100.0
power = 2
scale = {DEG!r}
[[cost]]   # d4 u1^2
kind = "input"
index = 0
weight = 10.0
power = 2
scale = {COP_UNIT!r}
[[cost]]   # d5 u2^2
kind = "input"
index = 1
weight = 10.0
power = 2
scale = {COP_UNIT!r}

[initial]
state = [{z1!r}, 0.0, 0.001, 0.001]

[noise]
process_torque_std_nm = [{e * COP_UNIT!r}, {e * COP_UNIT!r}]
measurement_std = [{e * DEG!r}, {e * DEG!r}, {e * DEG!r}, {e * DEG!r}]
""",
        )
print("wrote", len([f for f in os.listdir(HERE) if f.endswith(".toml")]), "scenarios into", HERE)
