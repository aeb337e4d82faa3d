"""Gait analysis of a predicted 3D skeleton: a floor frame fitted from the paws, footfalls (stance and swing
per paw), stride length, cadence, duty factor, speed, the gait's name, and joint-angle curves.

`analyse_gait(joints, fps)` -> `Gait` (arrays only); `gait_report(pred_dir, out_dir)` reads a folder
`rgbddog predict` wrote and writes gait.json, footfalls.csv, angles.csv, footfalls.png, angles.png.
Definitions: docs/gait.md.
"""
from .angles import ANGLES, joint_angles
from .floor import Floor, fit_floor
from .footfalls import PAWS, Gait, analyse_gait, name_gait
from .report import gait_report, read_frame_time

__all__ = ["ANGLES", "PAWS", "Floor", "Gait", "analyse_gait", "fit_floor", "gait_report", "joint_angles",
           "name_gait", "read_frame_time"]
