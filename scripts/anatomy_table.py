"""Anatomy of the procedural dogs against published canine proportions (issue 15, item 1).

Measures every breed preset (and a sample of random dogs) on the built dog (`make_dog`: neutral
standing joints and mesh), prints a markdown table of each preset beside its reference, the
out-of-reference flags and the random-dog distribution, and draws the side + front gallery.

    .venv/bin/python scripts/anatomy_table.py                 # table + flags to stdout
    .venv/bin/python scripts/anatomy_table.py --random 50 --gallery docs/gallery_side_front.png
    .venv/bin/python scripts/anatomy_table.py --anatomy 2 --gallery docs/gallery_side_front_v2.png   # revised

The measuring functions (`measure`, `head_landmarks`, ...) are importable (tests/body/test_anatomy.py).
Definitions (metres; body frame x left, y up, z forward, ground y = 0), all on the standing mesh and
joints of the built dog; "section" = the mesh's cross-section with the midline plane x = 0:

- H (withers, as standards measure it): the top of the section 10 % of H_gen behind the scapula tops
  (joints l/rShoulder), i.e. the topline "immediately behind the shoulder blade". Every ratio below
  is to this H. H_gen: the generator's own withers (`measure_withers_height`: top of the mesh in a
  band around the scapula tops, which on our dogs is already on the rising neck).
- body length: FCI/AKC point of shoulder to point of buttock, horizontal: the most forward mesh point
  of the trunk and shoulders (vertices skinned mostly to spine, shoulder or arm joints) within +-5 % H
  of the shoulder joint's height (lArm), to the most rearward mesh point of the trunk and thighs (not
  the tail) within +-5 % H of the hip joint's height (lLeg).
- chest depth: H minus the lowest mesh point of the rib cage (vertices skinned mostly to spine01/02).
- leg length: elbow joint (lForearm) height above the ground.
- neck angle: the neck01 -> head joint line above the horizontal; crest: the section's topline from
  the back behind the shoulder blades to the top of the head above the head joint (the poll).
- head: occiput = the head joint (our approximation: the skull base; the real occipital protuberance
  lies a little behind and above it); nose tip = the front end of the head on the section (the nose
  joint lies 2-16 % of the head length behind it). Stop: on the section's dorsal profile of the head
  (highest point per slice along the occiput -> nose axis, smoothed over 3 % of the head length) the
  concave crease where the nasal bridge leaves the cranium: the largest positive curvature between
  the top of the cranium and the nose joint. stop crease = that curvature x head length (small: no
  real stop); stop step = drop of the profile from the top of the cranium to 10 % of the head length
  past the stop, / head length. skull = occiput .. stop, muzzle = stop .. nose tip (along the axis);
  CFR (craniofacial ratio, Packer et al. 2015) = muzzle / skull.
- cephalic index: head width (widest pair of head-skinned vertices; ears have their own joints)
  x 100 / skull length ("CI cran", cranium definition) and / head length ("CI head", occiput to nose).
- scapula angle: the lShoulder -> lArm line below the horizontal, degrees.
- fore limb: scapula (lShoulder->lArm), humerus (lArm->lForearm), forearm (lForearm->lWrist),
  metacarpus (lWrist->lHand), digits (lHand->lFinger), each as a fraction of their sum (scapula top
  to toe tip, as Fischer & Lilje's foreleg length).
- hind limb: femur (lLeg->lLowerLeg), tibia (lLowerLeg->lAnkle), metatarsus (lAnkle->lFoot), digits.
- hind stance (`hind_stance`): metatarsus from the vertical (degrees, + = paw in front of the hock), stifle
  angle (femur to tibia) and hock angle (tibia to metatarsus), and the paw (midpoint of lFoot, lToe), toe
  tip and hock behind the point of buttock (the body length's), / H (+ = behind).
- tail: root angle (tailBase->tail1 above the horizontal, negative = down), mean angle (tailBase ->
  tailEnd), tail length (sum of the tail bones) / H; tail class from the angles (`tail_class`).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from rgbddog.body.dog import (Dog, make_dog, measure_body_length, measure_withers_back,  # noqa: E402
                              measure_withers_height, midline_section, section_top)
from rgbddog.body.params import PRESET_NAMES, preset, random_params  # noqa: E402
from rgbddog.body.skeleton import JOINT_INDEX as J  # noqa: E402

HEAD = ("head",)


def _dominant(dog: Dog) -> np.ndarray:
    """(V,) index of the joint that moves each vertex most."""
    return np.argmax(dog.weights, axis=1)


def _mask(dog: Dog, names) -> np.ndarray:
    return np.isin(_dominant(dog), [J[n] for n in names])


def _elev(v) -> float:
    """Angle of a vector above the horizontal (degrees)."""
    v = np.asarray(v, float)
    return math.degrees(math.atan2(v[1], math.hypot(v[0], v[2])))


def _len(X, a, b) -> float:
    return float(np.linalg.norm(X[J[b]] - X[J[a]]))


def body_length(dog: Dog, H: float) -> tuple[float, float, float]:
    """(length, z of the point of shoulder, z of the point of buttock), mesh, metres (module doc;
    `measure_body_length`, which anatomy 2's make_dog corrects the trunk with)."""
    return measure_body_length(dog.neutral_vertices, dog.weights, dog.neutral_joints, H)


def brisket_height(dog: Dog) -> float:
    """Lowest mesh point of the rib cage (vertices moved mostly by spine01/spine02), metres."""
    V = dog.neutral_vertices
    return float(V[_mask(dog, ("spine01", "spine02")), 1].min())


def head_frame(dog: Dog):
    """(origin = head joint, axis to the nose (unit), up (unit, in the sagittal plane), head length)."""
    X = dog.neutral_joints
    o, nose = X[J["head"]], X[J["nose"]]
    axis = nose - o
    L = float(np.linalg.norm(axis))
    axis = axis / L
    up = np.array([0.0, 1.0, 0.0]) - axis[1] * axis
    up /= np.linalg.norm(up)
    return o, axis, up, L


def sagittal_section(dog: Dog, per_segment: int = 8) -> np.ndarray:
    """(N, 3) points of the standing mesh's cross-section with the midline plane x = 0 (the polyline
    of triangle edges crossing the plane, each segment sampled at `per_segment` points)."""
    return midline_section(dog.neutral_vertices, dog.faces, per_segment)


def head_profile(dog: Dog, samples: int = 130, section: np.ndarray | None = None):
    """Dorsal midline profile of the head on the standing mesh (its sagittal section): (t (n,) distance
    along the head axis from the occiput, metres; h (n,) height of the top of the head above the
    axis there, NaN past the nose)."""
    o, axis, up, L = head_frame(dog)
    Q = (sagittal_section(dog) if section is None else section) - o
    t_pts, h_pts = Q @ axis, Q @ up
    near = (h_pts > -0.8 * L) & (h_pts < 1.2 * L) & (t_pts > -0.05 * L)
    t_pts, h_pts = t_pts[near], h_pts[near]
    t = np.linspace(0.0, 1.3 * L, samples)
    half = 0.5 * (t[1] - t[0]) + 0.004 * L
    h = np.full(len(t), np.nan)
    for k, tt in enumerate(t):
        sel = np.abs(t_pts - tt) < half
        if sel.any():
            h[k] = h_pts[sel].max()
    return t, h


def head_landmarks(dog: Dog, profile=None) -> dict:
    """Stop and nose tip on the dorsal profile, distances from the occiput (head joint) along the head
    axis, metres (module doc). stop: the concave crease where the nasal bridge leaves the cranium
    (largest positive curvature of the profile, smoothed over 3 % of the head length, between the top
    of the cranium and the nose joint); crease: that curvature times the head length (0 = no stop, the
    muzzle continues the cranium's curve); tip: the front end of the head surface on the axis (the
    nose leather); nose_joint: the nose joint's distance."""
    t, h = head_profile(dog) if profile is None else profile
    _, _, _, L = head_frame(dog)
    ok = ~np.isnan(h)
    tip = float(t[ok].max())
    t, h = t[ok], h[ok]
    dt = t[1] - t[0]
    sig = 0.03 * L / dt
    ker = np.exp(-0.5 * (np.arange(-int(4 * sig), int(4 * sig) + 1) / sig) ** 2)
    ker /= ker.sum()
    pad = len(ker) // 2
    hs = np.convolve(np.pad(h, pad, mode="edge"), ker, mode="valid")
    k_top = int(np.argmax(hs))
    d2 = np.gradient(np.gradient(hs, t), t)
    sel = np.nonzero((np.arange(len(t)) > k_top) & (t < L))[0]
    if len(sel) == 0:
        return {"stop": L, "crease": 0.0, "tip": tip, "nose_joint": L, "step": 0.0, "t": t, "h": h}
    k = sel[np.argmax(d2[sel])]
    k_after = min(np.searchsorted(t, t[k] + 0.1 * L), len(t) - 1)
    return {"stop": float(t[k]), "crease": float(max(d2[k], 0.0) * L), "tip": tip, "nose_joint": L,
            "step": float(hs[k_top] - hs[k_after]) / L, "t": t, "h": h}


def stop_point(dog: Dog) -> float:
    """Occiput (head joint) to stop along the head axis, metres (`head_landmarks`)."""
    return head_landmarks(dog)["stop"]


def head_width(dog: Dog) -> float:
    V = dog.neutral_vertices[_mask(dog, HEAD)]
    return float(V[:, 0].max() - V[:, 0].min())


def surface_top(dog: Dog, z: float, y_lo: float, y_hi: float, section: np.ndarray | None = None) -> float:
    """Height of the top of the standing mesh in the midline plane at forward position z (its sagittal
    section, between y_lo and y_hi), metres; NaN if the section has no point there."""
    P = sagittal_section(dog) if section is None else section
    return section_top(P, z, y_lo, y_hi, 0.004 * np.ptp(dog.neutral_joints[:, 2]))


def neck_crest_angle(dog: Dog, H: float, section: np.ndarray | None = None) -> float:
    """Angle above horizontal of the topline of the neck: from the top of the back immediately behind
    the shoulder blades (`withers_back`) to the top of the head above the head joint (the poll), on the
    mesh's midline section, degrees."""
    X = dog.neutral_joints
    z_w = X[[J["lShoulder"], J["rShoulder"]], 2].mean() - 0.10 * H
    zh, yh = X[J["head"], 2], X[J["head"], 1]
    y_w = surface_top(dog, z_w, 0.3 * H, 1.6 * H, section)
    y_p = surface_top(dog, zh, yh - 0.2 * H, yh + 0.6 * H, section)
    return _elev([0.0, y_p - y_w, zh - z_w])


def withers_back(dog: Dog, H: float, section: np.ndarray | None = None) -> float:
    """Withers height as a breed standard measures it: the topline immediately behind the shoulder
    blades (10 % of H behind the scapula tops, joints l/rShoulder), on the mesh's midline section
    (`measure_withers_back`, which anatomy 2's make_dog scales the dog by)."""
    return measure_withers_back(sagittal_section(dog) if section is None else section, dog.neutral_joints, H)


def _angle_at(X, a, b, c) -> float:
    """Angle at joint b between the bones to joints a and c, degrees."""
    u, v = X[J[a]] - X[J[b]], X[J[c]] - X[J[b]]
    return math.degrees(math.acos(float(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)))))


def hind_stance(X: np.ndarray, z_buttock: float, H: float) -> dict:
    """The standing hind leg (left): metatarsus (lAnkle -> lFoot) from the vertical, degrees (positive: the
    paw in front of the hock); stifle angle (femur to tibia at lLowerLeg) and hock angle (tibia to metatarsus
    at lAnkle), degrees; the paw (midpoint of lFoot and lToe), the toe tip (lToe) and the hock (lAnkle)
    behind the point of buttock (the mesh's, `body_length`), / H (positive: behind)."""
    met = X[J["lFoot"]] - X[J["lAnkle"]]
    paw_z = 0.5 * (X[J["lFoot"], 2] + X[J["lToe"], 2])
    return {"hind_metatarsus_deg": math.degrees(math.atan2(met[2], -met[1])),
            "stifle_deg": _angle_at(X, "lLeg", "lLowerLeg", "lAnkle"),
            "hock_deg": _angle_at(X, "lLowerLeg", "lAnkle", "lFoot"),
            "paw_behind_buttock": (z_buttock - paw_z) / H,
            "toe_behind_buttock": (z_buttock - X[J["lToe"], 2]) / H,
            "hock_behind_buttock": (z_buttock - X[J["lAnkle"], 2]) / H}


def measure(dog: Dog) -> dict:
    """Every measurement of the module doc for one built dog. Ratios are to the withers height as the
    standards measure it (`withers_back`); withers_gen_m is the generator's own (`measure_withers_height`)."""
    X, V = dog.neutral_joints, dog.neutral_vertices
    S = sagittal_section(dog)
    Hg = measure_withers_height(V, X)
    H = withers_back(dog, Hg, S)
    bl, _, z_buttock = body_length(dog, H)
    chest = H - brisket_height(dog)
    elbow = float(X[J["lForearm"], 1])
    o, axis, up, Lnose = head_frame(dog)
    t, h = head_profile(dog, section=S)
    lm = head_landmarks(dog, (t, h))
    Lhead = lm["tip"]                       # occiput .. nose leather
    skull, muzzle = lm["stop"], lm["tip"] - lm["stop"]
    width = head_width(dog)
    fore = {k: _len(X, a, b) for k, (a, b) in {
        "scapula": ("lShoulder", "lArm"), "humerus": ("lArm", "lForearm"), "forearm": ("lForearm", "lWrist"),
        "metacarpus": ("lWrist", "lHand"), "digits": ("lHand", "lFinger")}.items()}
    hind = {k: _len(X, a, b) for k, (a, b) in {
        "femur": ("lLeg", "lLowerLeg"), "tibia": ("lLowerLeg", "lAnkle"), "metatarsus": ("lAnkle", "lFoot"),
        "digits": ("lFoot", "lToe")}.items()}
    fsum, hsum = sum(fore.values()), sum(hind.values())
    tail_names = ("tailBase", "tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd")
    tail_len = sum(_len(X, a, b) for a, b in zip(tail_names[:-1], tail_names[1:]))
    return {
        "name": dog.name,
        "withers_m": H,
        "withers_gen_m": Hg,
        "gen_over_back": Hg / H,
        "body_len_ratio": bl / H,
        "chest_depth_ratio": chest / H,
        "leg_ratio": elbow / H,
        "neck_angle_deg": _elev(X[J["head"]] - X[J["neck01"]]),
        "neck_crest_deg": neck_crest_angle(dog, H, S),
        "head_len_ratio": Lhead / H,
        "head_pitch_deg": _elev(axis),
        "skull_len_ratio": skull / H,
        "muzzle_len_ratio": muzzle / H,
        "cfr": muzzle / skull,
        "stop_crease": lm["crease"],
        "stop_step": lm["step"],
        "nose_joint_behind_tip": (lm["tip"] - Lnose) / Lhead,
        "ci_cranial": 100.0 * width / skull,
        "ci_head": 100.0 * width / Lhead,
        **{f"fore_{k}": v / fsum for k, v in fore.items()},
        **{f"hind_{k}": v / hsum for k, v in hind.items()},
        "scapula_deg": -_elev(X[J["lArm"]] - X[J["lShoulder"]]),
        "femur_over_scapula": hind["femur"] / fore["scapula"],
        "tibia_over_forearm": hind["tibia"] / fore["forearm"],
        **hind_stance(X, z_buttock, H),
        "tail_root_deg": _elev(X[J["tail1"]] - X[J["tailBase"]]),
        "tail_mean_deg": _elev(X[J["tailEnd"]] - X[J["tailBase"]]),
        "tail_len_ratio": tail_len / H,
        "tail_tip_below_hock": float(X[J["tailEnd"], 1] - X[J["lAnkle"], 1]) / H,
    }


# --------------------------------------------------------------------------- references
# Each value: (lo, hi, source key) for the measured quantity, or a text class for the tail.
# Numbers are quoted from the sources in docs/anatomy.md; where a standard says "slightly longer",
# "square" or "equal", the numeric band is OUR reading of the words and is marked "ours" there:
#   square = 0.97-1.03, slightly longer (slightly more) = 1.0-1.1 (leg: 0.50-0.55), equal = 0.9-1.1,
#   "longer than tall" (JRT) = 1.0-1.2, "slightly shorter" muzzle (JRT) = 0.8-1.0, brachycephalic CFR
#   0.16-0.5 (Packer: BOAS below 0.5; Liu's pugs down to 0.16), dolichocephalic CFR >= 1.
SQUARE, SLIGHTLY_LONGER, EQUAL = (0.97, 1.03), (1.0, 1.1), (0.9, 1.1)
REFERENCES: dict[str, dict] = {
    "chihuahua": {"body_len_ratio": (*SLIGHTLY_LONGER, "FCI-218"), "head_type": "short muzzle (FCI-218)",
                  "tail": ("high", "FCI-218")},
    "jack_russell": {"body_len_ratio": (1.0, 1.2, "FCI-345"), "chest_depth_ratio": (0.5, 0.5, "FCI-345"),
                     "leg_ratio": (0.5, 0.5, "FCI-345"), "cfr": (0.8, 1.0, "FCI-345"), "tail": ("any", "FCI-345")},
    "dachshund": {"body_len_ratio": (1.7, 1.8, "FCI-148"), "leg_ratio": (0.333, 0.333, "FCI-148"),
                  "chest_depth_ratio": (0.667, 0.667, "FCI-148")},
    "corgi": {"body_len_ratio": (1.4, None, "AKC-PWC"), "cfr": (0.6, 0.6, "KC-PWC")},
    "pug": {"body_len_ratio": (*SQUARE, "FCI-253"), "cfr": (0.16, 0.5, "PACKER"), "tail": ("curl", "FCI-253")},
    "beagle": {"cfr": (*EQUAL, "FCI-161")},
    "basset_hound": {"cfr": (1.0, 1.1, "FCI-163")},
    "bulldog": {"cfr": (0.16, 0.5, "PACKER")},
    "whippet": {"body_len_ratio": (*SLIGHTLY_LONGER, "AKC-WHIP"), "cfr": (1.0, None, "DOLICHO"),
                "tail": ("low", "AKC-WHIP")},
    "greyhound": {"cfr": (1.0, None, "DOLICHO"), "tail": ("low", "AKC-GREY")},
    "border_collie": {"body_len_ratio": (*SLIGHTLY_LONGER, "FCI-BC"), "cfr": (*EQUAL, "FCI-BC")},
    "labrador": {"body_len_ratio": (1.0, 1.1, "AKC-LAB"), "leg_ratio": (0.5, 0.5, "AKC-LAB"),
                 "cfr": (*EQUAL, "DOLICHO")},
    "german_shepherd": {"body_len_ratio": (1.10, 1.17, "FCI-166"), "chest_depth_ratio": (0.45, 0.48, "SV-166"),
                        "head_len_ratio": (0.40, 0.40, "FCI-166"), "cfr": (1.0, 1.0, "FCI-166")},
    "husky": {"body_len_ratio": (*SLIGHTLY_LONGER, "AKC-SIB"), "cfr": (1.0, 1.0, "AKC-SIB"),
              "leg_ratio": (0.5, 0.55, "FCI-270"),
              "tail": ("any", "AKC-SIB")},
    "boxer": {"body_len_ratio": (*SQUARE, "FCI-144"), "chest_depth_ratio": (0.5, 0.5, "FCI-144"),
              "cfr": (0.5, 0.5, "FCI-144")},
    "dalmatian": {"body_len_ratio": (1.0, 1.11, "FCI-DAL"), "cfr": (*EQUAL, "AKC-DAL")},
    "poodle": {"body_len_ratio": (*SLIGHTLY_LONGER, "FCI-POODLE"), "leg_ratio": (0.556, 0.556, "FCI-POODLE"),
               "cfr": (0.9, 0.9, "FCI-POODLE"), "head_len_ratio": (0.40, 0.45, "FCI-POODLE")},
    "rottweiler": {"body_len_ratio": (1.0, 1.15, "FCI-147"), "scapula_deg": (45.0, 45.0, "FCI-147"), "chest_depth_ratio": (0.5, 0.5, "FCI-147"),
                   "cfr": (None, 1.0, "AKC-ROT"), "tail": ("level", "AKC-ROT")},
    "great_dane": {"body_len_ratio": (1.0, 1.05, "DANE"), "cfr": (*EQUAL, "DKK-1935"), "tail": ("level", "ANKC-GD")},
    "saint_bernard": {"body_len_ratio": (1.11, 1.2, "FCI-61"), "leg_ratio": (0.5, None, "SHOWSIGHT-SB"),
                      "head_len_ratio": (0.33, 0.37, "FCI-61"), "cfr": (0.5, 0.6, "FCI-61")},
}
#: reference for every preset (FCI Cane Corso, SV and our reading): chest depth about half the height
GENERIC = {"chest_depth_ratio": (0.45, 0.55, "CHEST"), "fore_humerus": (0.27, 0.27, "FISCHER"),
           "fore_scapula": (0.24, 0.34, "FISCHER")}
#: short-legged (chondrodystrophic) and bull breeds, whose standards ask for other chest depths
NO_GENERIC_CHEST = ("dachshund", "corgi", "basset_hound", "bulldog", "pug")
TOLERANCE = 0.10
NO_STOP_CREASE = 2.0   # stop crease below this: the profile has no stop (pug, bulldog presets)   # flag a measurement outside [lo, hi] by more than this fraction


def tail_class(m: dict) -> str:
    """low (hanging), level, high (raised), curl (over the back) from the tail root and mean angles."""
    if m["tail_mean_deg"] > 60 or (m["tail_root_deg"] > 30 and m["tail_mean_deg"] > 45):
        return "curl"
    if m["tail_root_deg"] >= 20 or m["tail_mean_deg"] >= 20:
        return "high"
    if m["tail_root_deg"] > -25:
        return "level"
    return "low"


def check(name: str, m: dict) -> dict[str, tuple]:
    """{metric: (value, lo, hi, source, off)}: off = True where the value is outside the reference
    band by more than TOLERANCE (relative to the nearest bound)."""
    refs = {k: v for k, v in GENERIC.items() if not (k == "chest_depth_ratio" and name in NO_GENERIC_CHEST)}
    refs.update({k: v for k, v in REFERENCES.get(name, {}).items() if k not in ("tail", "head_type")})
    out = {}
    for k, (lo, hi, src) in refs.items():
        v = m[k]
        off = (lo is not None and v < lo * (1 - TOLERANCE)) or (hi is not None and v > hi * (1 + TOLERANCE))
        if k == "cfr" and m["stop_crease"] < NO_STOP_CREASE:
            off = True                         # no stop at all: the head is one dome
        out[k] = (v, lo, hi, src, bool(off))
    t = REFERENCES.get(name, {}).get("tail")
    if t is not None:
        cls = tail_class(m)
        ok = t[0] == "any" or cls == t[0] or (t[0] == "high" and cls == "curl")
        out["tail"] = (cls, t[0], None, t[1], not ok)
    return out


# --------------------------------------------------------------------------- output
COLUMNS = [("withers_m", "withers m", 2), ("gen_over_back", "H_gen/H", 2), ("body_len_ratio", "body len/H", 2), ("chest_depth_ratio", "chest/H", 2),
           ("leg_ratio", "elbow/H", 2), ("neck_angle_deg", "neck °", 0), ("neck_crest_deg", "crest °", 0),
           ("head_len_ratio", "head/H", 2), ("cfr", "muzzle/skull", 2), ("stop_crease", "stop crease", 1), ("stop_step", "stop step", 2), ("ci_cranial", "CI cran", 0),
           ("ci_head", "CI head", 0), ("scapula_deg", "scap °", 0), ("fore_scapula", "scap", 2), ("fore_humerus", "hum", 2),
           ("fore_forearm", "fore", 2), ("fore_metacarpus", "metac", 2), ("hind_femur", "femur", 2),
           ("hind_tibia", "tibia", 2), ("hind_metatarsus", "metat", 2), ("hind_metatarsus_deg", "metat °", 0),
           ("stifle_deg", "stifle °", 0), ("hock_deg", "hock °", 0), ("paw_behind_buttock", "paw behind/H", 2),
           ("hock_behind_buttock", "hock behind/H", 2), ("tail_root_deg", "tail root °", 0),
           ("tail_len_ratio", "tail/H", 2)]


def _fmt(v, nd):
    return f"{v:.{nd}f}"


def _ref_text(lo, hi, nd=2):
    if lo is None:
        return f"≤{hi:.{nd}f}"
    if hi is None:
        return f"≥{lo:.{nd}f}"
    return f"{lo:.{nd}f}" if lo == hi else f"{lo:.{nd}f}–{hi:.{nd}f}"


def table_measured(rows: list[dict]) -> str:
    head = "| dog | " + " | ".join(c[1] for c in COLUMNS) + " | tail class |"
    sep = "|---|" + "---|" * (len(COLUMNS) + 1)
    lines = [head, sep]
    for m in rows:
        flags = check(m["name"], m)
        cells = []
        for key, _, nd in COLUMNS:
            s = _fmt(m[key], nd)
            if key == "cfr" and m["stop_crease"] < NO_STOP_CREASE:
                s = f"{s} (no stop)"
            cells.append(f"**{s}**" if key in flags and flags[key][4] else s)
        tc = tail_class(m)
        cells.append(f"**{tc}**" if "tail" in flags and flags["tail"][4] else tc)
        lines.append(f"| {m['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_vs_reference(rows: list[dict]) -> str:
    lines = ["| preset | measurement | ours | reference | source |", "|---|---|---|---|---|"]
    for m in rows:
        for k, (v, lo, hi, src, off) in check(m["name"], m).items():
            if k in GENERIC:
                continue
            if k == "tail":
                ours, ref = v, lo
            else:
                ours, ref = f"{v:.2f}", _ref_text(lo, hi)
                if k == "cfr" and m["stop_crease"] < NO_STOP_CREASE:
                    ours += " (no stop)"
            lines.append(f"| {m['name']} | {k} | {'**' + ours + '**' if off else ours} | {ref} | {src} |")
    return "\n".join(lines)


def flag_list(rows: list[dict]) -> list[str]:
    out = []
    for m in rows:
        for k, (v, lo, hi, src, off) in check(m["name"], m).items():
            if off:
                ref = lo if k == "tail" else _ref_text(lo, hi)
                ours = v if k == "tail" else f"{v:.2f}"
                if k == "cfr" and m["stop_crease"] < NO_STOP_CREASE:
                    ours += " (no stop)"
                out.append(f"{m['name']}: {k} = {ours}, reference {ref} ({src})")
    return out


def distribution(rows: list[dict]) -> str:
    lines = ["| measurement | min | 10 % | median | 90 % | max |", "|---|---|---|---|---|---|"]
    for key, label, nd in COLUMNS:
        a = np.array([m[key] for m in rows])
        q = np.percentile(a, [0, 10, 50, 90, 100])
        lines.append(f"| {label} | " + " | ".join(_fmt(x, nd) for x in q) + " |")
    return "\n".join(lines)


def random_checks(rows: list[dict]) -> str:
    """Counts of random dogs with anatomy no breed standard allows (thresholds in the text)."""
    n = len(rows)
    long_legged = [m for m in rows if m["leg_ratio"] > 0.4]
    checks = [
        ("no visible muzzle (CFR < 0.1: the cranium reaches the nose)", sum(m["cfr"] < 0.1 for m in rows), n),
        ("no stop at all (stop crease < %.0f)" % NO_STOP_CREASE, sum(m["stop_crease"] < NO_STOP_CREASE for m in rows), n),
        ("long-legged (elbow/H > 0.4) but body length/H > 1.2 (longest such standards: GSD 1.17, saint bernard 1.2)",
         sum(m["body_len_ratio"] > 1.2 for m in long_legged), len(long_legged)),
        ("long-legged and chest/H outside 0.45-0.55 by > 10 %",
         sum(not 0.405 <= m["chest_depth_ratio"] <= 0.605 for m in long_legged), len(long_legged)),
        ("humerus < 0.243 of the foreleg (27 % - 10 %)", sum(m["fore_humerus"] < 0.243 for m in rows), n),
        ("short-legged (elbow/H < 0.35) and withers > 0.45 m", sum(m["leg_ratio"] < 0.35 and m["withers_m"] > 0.45
                                                                 for m in rows), n),
    ]
    return "\n".join(f"- {text}: {k} of {total}" for text, k, total in checks)


# --------------------------------------------------------------------------- gallery
def _save_small_png(fig, path: Path, dpi: int) -> None:
    """Save a figure as a 256-colour PNG (a third of the size of the full-colour one)."""
    import io
    from PIL import Image
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    Image.open(buf).convert("RGB").quantize(256).save(path, optimize=True)


def gallery(dogs: list[Dog], rows: list[dict], path: Path, per_row: int = 4, anatomy: int = 1) -> None:
    """Every dog from the side (facing right) and from the front, each at its own scale, with dashed
    lines at the withers (grey), the elbow (blue) and the brisket (red) so proportions can be read off."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rgbddog.viz.meshplot import draw_mesh

    n_rows = math.ceil(len(dogs) / per_row)
    fig, axes = plt.subplots(n_rows, per_row, figsize=(5.0 * per_row, 2.9 * n_rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, (dog, m) in enumerate(zip(dogs, rows)):
        ax = axes[i // per_row, i % per_row]
        V = dog.neutral_vertices
        H = m["withers_m"]
        color = (0.80, 0.64, 0.47)
        lo, hi = draw_mesh(ax, V, dog.faces, -90.0, 0.0, color=color)        # right side, nose to the right
        x_front = hi[0] + 0.12 * H - V[:, 0].min()                              # front view: screen x = x
        flo, fhi = draw_mesh(ax, V, dog.faces, 0.0, 0.0, color=color, offset=(x_front, 0.0))
        for y, c in ((H, "0.4"), (m["leg_ratio"] * H, "tab:blue"), ((1 - m["chest_depth_ratio"]) * H, "tab:red")):
            ax.plot([lo[0], fhi[0]], [y, y], color=c, lw=0.6, ls="--")
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_xlim(lo[0] - 0.03 * H, fhi[0] + 0.03 * H)
        ax.set_ylim(-0.04 * H, max(V[:, 1].max(), H) * 1.05)
        ax.set_aspect("equal")
        ax.set_title(f"{dog.name.replace('_', ' ')} {H:.2f} m: L/H {m['body_len_ratio']:.2f}, chest/H "
                     f"{m['chest_depth_ratio']:.2f}, neck {m['neck_angle_deg']:.0f}°, CFR {m['cfr']:.2f}",
                     fontsize=8)
    version = "" if anatomy == 1 else f" (anatomy version {anatomy})"
    fig.suptitle(f"rgbddog presets{version} in the neutral stance, side and front, each at its own scale "
                 "(dashed: withers grey, elbow blue, brisket red)", fontsize=10)
    fig.tight_layout()
    _save_small_png(fig, path, dpi=72)
    plt.close(fig)


def heads_figure(dogs: list[Dog], path: Path, per_row: int = 5) -> None:
    """Side view of every head (its own scale) with the dorsal profile, the measured stop (red) and
    the nose joint (blue), for checking the stop detector and the head shapes by eye."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rgbddog.viz.meshplot import draw_mesh

    n_rows = math.ceil(len(dogs) / per_row)
    fig, axes = plt.subplots(n_rows, per_row, figsize=(3.2 * per_row, 2.6 * n_rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, dog in enumerate(dogs):
        ax = axes[i // per_row, i % per_row]
        V = dog.neutral_vertices
        o, axis, up, L = head_frame(dog)
        lm = head_landmarks(dog)
        draw_mesh(ax, V, dog.faces, -90.0, 0.0, color=(0.80, 0.64, 0.47))
        # profile and landmarks in screen coordinates (side view from the right: screen = (z, y))
        P = o[None] + lm["t"][:, None] * axis + lm["h"][:, None] * up
        ax.plot(P[:, 2], P[:, 1], color="k", lw=0.8)
        for tt, c in ((lm["stop"], "tab:red"), (lm["nose_joint"], "tab:blue")):
            q = o + tt * axis
            ax.plot([q[2], q[2] + 0.4 * L * up[2]], [q[1], q[1] + 0.4 * L * up[1]], color=c, lw=1.2)
        ax.plot([o[2]], [o[1]], "o", color="tab:green", ms=3)
        ax.set_xlim(o[2] - 0.55 * L, o[2] + 1.35 * L)
        ax.set_ylim(o[1] - 0.8 * L, o[1] + 0.7 * L)
        ax.set_aspect("equal")
        ax.set_title(dog.name.replace("_", " "), fontsize=9)
    fig.suptitle("heads from the right: dorsal profile (black), occiput = head joint (green), measured "
                 "stop (red), nose joint (blue)", fontsize=10)
    fig.tight_layout()
    _save_small_png(fig, path, dpi=72)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--random", type=int, default=0, help="random dogs (seeds 0..N-1) for the distribution")
    ap.add_argument("--gallery", type=Path, default=None, help="PNG of every preset from the side and the front")
    ap.add_argument("--heads", type=Path, default=None, help="PNG of every preset's head with the stop")
    ap.add_argument("--json", type=Path, default=None, help="write every measurement as JSON")
    ap.add_argument("--presets", default=",".join(PRESET_NAMES), help="comma-separated presets")
    ap.add_argument("--anatomy", type=int, choices=(1, 2), default=1,
                    help="generator version: 1 the training data's dogs, 2 the revised one (docs/anatomy.md)")
    args = ap.parse_args(argv)
    t0 = time.time()
    a = args.anatomy
    dogs = [make_dog(preset(n, a), anatomy=a) for n in args.presets.split(",") if n]
    rows = [measure(d) for d in dogs]
    rand = [measure(make_dog(random_params(s, anatomy=a), anatomy=a)) for s in range(args.random)]
    if args.json:
        args.json.write_text(json.dumps({"presets": rows, "random": rand}, indent=1))
    if rows:
        print("## Measured (presets)\n")
        print(table_measured(rows))
        print("\n## Presets beside their breed-standard references\n")
        print(table_vs_reference(rows))
        print("\n## Outside the reference by more than 10 %\n")
        print("\n".join(f"- {s}" for s in flag_list(rows)))
    if rand:
        print(f"\n## Random dogs (seeds 0..{args.random - 1}): distribution\n")
        print(distribution(rand))
        print()
        print(random_checks(rand))
        if rows:
            print("\nPresets for comparison:\n")
            print(distribution(rows))
    if args.gallery:
        gallery(dogs, rows, args.gallery, anatomy=a)
    if args.heads:
        heads_figure(dogs, args.heads)
    print(f"\n({len(dogs) + len(rand)} dogs, {time.time() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
