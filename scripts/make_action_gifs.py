"""Write docs/actions/<action>.gif: every generated action, for a look.

    .venv/bin/python scripts/make_action_gifs.py [--dog labrador] [--seconds 3]
"""
import argparse
from pathlib import Path

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.files import atomic_write
from rgbddog.motion.generate import ACTIONS, ActionSpec, generate
from rgbddog.viz.anim import motion_gif

ap = argparse.ArgumentParser()
ap.add_argument("--dog", default="labrador")
ap.add_argument("--seconds", type=float, default=3.0)
ap.add_argument("--out", default="docs/actions")
args = ap.parse_args()
dog = make_dog(preset(args.dog))
for action in ACTIONS:
    motion, props = generate(dog, ActionSpec(action, seconds=args.seconds))
    gif = motion_gif(dog, motion, max_frames=24, size_px=280, title=f"{action} ({args.dog})", props=props)
    path = atomic_write(Path(args.out) / f"{action}.gif", lambda f: f.write(gif))
    print(f"wrote {path} ({len(gif) // 1024} KB)")
