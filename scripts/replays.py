"""The thesis replays beside the thesis's stated figures (the table in docs/model.md comes from here).

Run: python scripts/replays.py
Each scenario is flown as shipped (neutral buoyancy, B = W) and with the default
set's 7 N of positive buoyancy, to show what the buoyancy does to these open-loop runs.
"""

import remus_control  # noqa: F401  before numpy: one BLAS kernel on every machine (remus_control/reproducibility.py)

# isort: split
from pathlib import Path

import numpy as np

import remus_control as rc
from remus_control.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def figures(name: str, buoyant: bool) -> dict:
    sc = load_scenario(ROOT / f"designs/scenarios/{name}.toml")
    v = sc.make_vehicle()
    if buoyant:
        v = v.replace(B=306.0)
    tr = rc.simulate(v, sc.x0, sc.times(), sc.inputs(v))
    t, z, th, r = tr.t, tr.z, tr.deg("theta"), tr.deg("r")
    at = lambda T: float(np.interp(T, t, z) - z[0])  # noqa: E731
    out = {"max |pitch| (deg)": float(np.max(np.abs(th)))}
    if name == "horizontal_plane":
        out["yaw rate 30-35 s (deg/s)"] = float(np.mean(r[(t > 30) & (t < 35)]))
        out["yaw rate 60-65 s (deg/s)"] = float(np.mean(r[t > 60]))
        out["depth change at 65 s (m)"] = at(65.0)
    else:
        out["pitch at 4 s (deg)"] = float(np.interp(4.0, t, th))
        out["depth change at 4 s (m)"] = at(4.0)
        out["depth change at 6 s (m)"] = at(6.0)
        out["depth change at 10 s (m)"] = at(10.0)
    return out


def main():
    thesis = {
        "horizontal_plane": "+-4 deg rudder: yaw rate about 10 deg/s",
        "pitch_up": "2 s of -4 deg: about 0.5 m of depth change, 20 deg of pitch",
        "pitch_down": "2 s of +8 deg (thesis 8.4.2, Fig. 8-15): about 0.6 m and 30 deg of pitch at 4 s",
    }
    print("| scenario | thesis | figure | B = W (shipped) | B = W + 7 N |")
    print("|---|---|---|---|---|")
    for name in ("horizontal_plane", "pitch_up", "pitch_down"):
        a, b = figures(name, False), figures(name, True)
        for k in a:
            print(f"| {name} | {thesis[name]} | {k} | {a[k]:.2f} | {b[k]:.2f} |")


if __name__ == "__main__":
    main()
