"""Peer for `tworotor estimate`: the same single-axis job with x-io's Fusion (imufusion).

Reads a sensor log (t,theta,y_a,y_g), feeds Fusion's AHRS one sample at a time with the gyro on
the x axis and the accelerometer's gravity vector rebuilt from the inclination y_a, and prints
P = sum (roll - theta)^2 as JSON, like `tworotor estimate --json`.
"""

import json
import math
import sys

import imufusion
import numpy as np
import pandas as pd


def main(path: str) -> None:
    df = pd.read_csv(path)
    t = df["t"].to_numpy()
    ts = (t[-1] - t[0]) / (len(t) - 1)
    ahrs = imufusion.Ahrs()
    settings = imufusion.AhrsSettings()
    settings.sample_rate = 1.0 / ts
    settings.gain = 0.5
    ahrs.set_settings(settings)
    theta = df["theta"].to_numpy()
    ya = np.radians(df["y_a"].to_numpy())
    yg = df["y_g"].to_numpy()
    acc = np.stack([np.zeros_like(ya), np.sin(ya), np.cos(ya)], axis=1)
    gyro = np.stack([yg, np.zeros_like(yg), np.zeros_like(yg)], axis=1)
    est = np.empty(len(t))
    for i in range(len(t)):
        ahrs.update_no_magnetometer(gyro[i], acc[i])
        est[i] = imufusion.quaternion_to_euler(ahrs.get_quaternion())[0]
    p = float(np.sum((est - theta) ** 2))
    print(json.dumps({"P": p, "rms": math.sqrt(p / len(t)), "n": len(t), "peer": "imufusion"}))


if __name__ == "__main__":
    main(sys.argv[1])
