#!/usr/bin/env python3
"""Steps an FMU of the single inverted pendulum with FMPy through the torques a stance run
applied, tick by tick, and compares its states with the run's (independent of stance: FMPy
loads and drives the FMU itself).

    python fmpy_check.py MODEL.fmu RUN_DIR [--out result.json]

RUN_DIR is a run directory of `stance run` (its trajectory.csv and `stance model --json`'s
parameters in model.json beside it): at tick k the body gets the applied torque plus the
joint disturbance plus the external one, held over [t_k, t_k+1), and the FMU's state after
the step is compared with the run's true state at tick k+1.
"""

import argparse
import csv
import json
import os
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmu")
    ap.add_argument("run_dir")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    model = json.load(open(os.path.join(a.run_dir, "model.json")))
    rows = list(csv.DictReader(open(os.path.join(a.run_dir, "trajectory.csv"))))
    md = read_model_description(a.fmu, validate=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(a.fmu)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="check")
    fmu.instantiate()
    p = model["parameters"]
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["mass"], vr["inertia"], vr["com_height"], vr["gravity"], vr["theta0"], vr["theta_rate0"]],
                [p["mass_kg"], p["inertia_kg_m2"], p["com_height_m"], p["gravity_m_s2"],
                 float(rows[0]["true_theta_rad"]), float(rows[0]["true_theta_rate_rad_s"])])
    fmu.setInteger([vr["substeps"]], [int(model["substeps"])])
    fmu.exitInitializationMode()
    dt = float(model["dt_s"])
    worst = 0.0
    for k in range(len(rows) - 1):
        r, nxt = rows[k], rows[k + 1]
        tau = float(r["applied_ankle_torque_nm"]) + float(r["disturbance_ankle_torque_nm"]) + float(r["external_ankle_torque_nm"])
        fmu.setReal([vr["u_ankle"]], [tau])
        fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
        th, w = fmu.getReal([vr["theta"], vr["theta_rate"]])
        worst = max(worst, abs(th - float(nxt["true_theta_rad"])), abs(w - float(nxt["true_theta_rate_rad_s"])))
    fmu.terminate()
    fmu.freeInstance()
    result = {"steps": len(rows) - 1, "max_abs_state_difference": worst, "fmpy_model_identifier": md.coSimulation.modelIdentifier}
    print(json.dumps(result))
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(result, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
