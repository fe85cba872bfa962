#!/usr/bin/env python3
"""Writes configs/skeletons/*.yaml and configs/marker_sets/*.yaml.

The left side is the exact mirror of the right side (x -> -x), so it is generated
rather than typed twice. Run from the repository root: python3 configs/generate_actor_configs.py
Skeleton frame: +Y up, +Z forward (the actor faces +Z), +X is the actor's left.
Rest pose is a T-pose with palms down: the right arm points along -X, the left along +X.
Dimensions: adult of ~1.75 m (shoulder height ~1.43 m, arm span ~1.78 m, hand length
~19 cm, anthropometric phalanx ratios).
"""
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def norm(v):
    n = math.sqrt(sum(c * c for c in v))
    return [c / n for c in v]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def quat_from_axes(x, y, z):
    """Quaternion (w, x, y, z) of the rotation whose columns are the axes x, y, z."""
    m = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]]
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    if q[0] < 0:
        q = [-c for c in q]
    return norm(q)


def frame_from_x_z(x, z_hint):
    """Right-handed frame with x exactly along `x` and z as close as possible to z_hint."""
    x = norm(x)
    z = norm([a - dot(z_hint, x) * b for a, b in zip(z_hint, x)])
    y = cross(z, x)
    return x, y, z


def mirror_offset(o):
    return [-o[0], o[1], o[2]]


def mirror_limits(lim):
    # A reflection x -> -x keeps rotations about x and negates those about y and z.
    return {"x": lim["x"], "y": [-lim["y"][1], -lim["y"][0]], "z": [-lim["z"][1], -lim["z"][0]]}


def mirror_quat(q):
    return [q[0], q[1], -q[2], -q[3]]


LOCK = [0, 0]


def J(name, parent, offset, order="ZXY", x=LOCK, y=LOCK, z=LOCK, orient=None):
    return {"name": name, "parent": parent, "offset": offset, "order": order,
            "limits": {"x": x, "y": y, "z": z}, "orient": orient}


def E(name, parent, offset):
    return {"name": name, "parent": parent, "offset": offset, "end": True}


# Right-hand finger geometry: MCP position in the RightHand frame and the lengths of
# proximal, middle and distal (to the fingertip) segments, metres.
FINGERS = {
    "Index": ([-0.090, 0.000, 0.022], [0.040, 0.023, 0.020], [-20, 15]),
    "Middle": ([-0.093, 0.000, 0.002], [0.045, 0.027, 0.021], [-15, 15]),
    "Ring": ([-0.088, -0.001, -0.017], [0.042, 0.026, 0.020], [-15, 20]),
    "Pinky": ([-0.080, -0.004, -0.034], [0.033, 0.019, 0.018], [-15, 30]),
}
THUMB_BASE = [-0.022, -0.012, 0.022]
THUMB_LENGTHS = [0.045, 0.032, 0.027]
# Thumb at rest points forward-outward and slightly down; its pad faces the fingers
# and the palm side, so its own flexion (about local z) opposes it to the fingers.
THUMB_DIR = norm([-1.0, 0.05, 0.55])
THUMB_PAD = norm([0.0, -1.0, -0.3])


def thumb_orient():
    x = [-c for c in THUMB_DIR]            # local +x points back along the thumb (like the fingers)
    nail = [-c for c in THUMB_PAD]
    x, y, z = frame_from_x_z(x, [0, 0, 1])  # provisional, fixed below
    # We want local -x = THUMB_DIR and local +y = nail (orthogonalised).
    xa = norm([-c for c in THUMB_DIR])
    ya = norm([a - dot(nail, xa) * b for a, b in zip(nail, xa)])
    za = cross(xa, ya)
    return quat_from_axes(xa, ya, za)


def right_side(hand_scale):
    s = hand_scale
    j = []
    j.append(J("RightShoulder", "Spine1", [-0.030, 0.160, 0.010], "YZX", y=[-15, 20], z=[-25, 10]))
    j.append(J("RightArm", "RightShoulder", [-0.150, 0.0, 0.0], "YZX", x=[-80, 90], y=[-40, 130], z=[-90, 95]))
    j.append(J("RightForeArm", "RightArm", [-0.280, 0.0, 0.0], "YXZ", x=[-85, 85], y=[0, 145]))
    j.append(J("RightHand", "RightForeArm", [-0.250, 0.0, 0.0], "ZYX", y=[-30, 20], z=[-70, 80]))
    q = thumb_orient()
    d = THUMB_DIR
    base = [c * s for c in THUMB_BASE]
    L = [c * s for c in THUMB_LENGTHS]
    # Thumb offsets are expressed in the parent frame; with the orientation q on Thumb1,
    # the children of Thumb1 lie along its local -x.
    j.append(J("RightHandThumb1", "RightHand", base, "ZYX", x=[-20, 30], y=[-30, 30], z=[-20, 50], orient=q))
    j.append(J("RightHandThumb2", "RightHandThumb1", [-L[0], 0, 0], "ZYX", y=[-10, 10], z=[-10, 60]))
    j.append(J("RightHandThumb3", "RightHandThumb2", [-L[1], 0, 0], "ZYX", z=[-15, 80]))
    j.append(E("RightHandThumbTip", "RightHandThumb3", [-L[2], 0, 0]))
    for f, (mcp, lens, abd) in FINGERS.items():
        mcp = [c * s for c in mcp]
        lens = [c * s for c in lens]
        j.append(J(f"RightHand{f}1", "RightHand", mcp, "ZYX", y=abd, z=[-20, 90]))
        j.append(J(f"RightHand{f}2", f"RightHand{f}1", [-lens[0], 0, 0], "ZYX", z=[0, 110]))
        j.append(J(f"RightHand{f}3", f"RightHand{f}2", [-lens[1], 0, 0], "ZYX", z=[0, 80]))
        j.append(E(f"RightHand{f}Tip", f"RightHand{f}3", [-lens[2], 0, 0]))
    return j


def legs_right():
    return [
        J("RightUpLeg", "Hips", [-0.090, -0.060, 0.0], "ZXY", x=[-120, 30], y=[-40, 40], z=[-45, 20]),
        J("RightLeg", "RightUpLeg", [0.0, -0.430, 0.0], "ZXY", x=[0, 140]),
        J("RightFoot", "RightLeg", [0.0, -0.420, 0.0], "ZXY", x=[-45, 30], z=[-20, 20]),
        E("RightToeEnd", "RightFoot", [0.0, -0.075, 0.140]),
    ]


def mirror(joint):
    m = dict(joint)
    m["name"] = joint["name"].replace("Right", "Left")
    m["parent"] = joint["parent"].replace("Right", "Left")
    m["offset"] = mirror_offset(joint["offset"])
    if not joint.get("end"):
        m["limits"] = mirror_limits(joint["limits"])
        if joint["orient"] is not None:
            m["orient"] = mirror_quat(joint["orient"])
    return m


def skeleton(hand_scale):
    j = [J("Hips", None, [0, 0, 0], "ZXY", x=[-30, 30], y=[-45, 45], z=[-20, 20]),
         J("Spine", "Hips", [0, 0.100, 0.0], "ZXY", x=[-30, 60], y=[-40, 40], z=[-30, 30]),
         J("Spine1", "Spine", [0, 0.150, 0.0], "ZXY", x=[-20, 40], y=[-30, 30], z=[-20, 20]),
         J("Neck", "Spine1", [0, 0.220, 0.0], "ZXY", x=[-40, 60], y=[-70, 70], z=[-40, 40]),
         J("Head", "Neck", [0, 0.100, 0.010], "ZXY", x=[-30, 40], y=[-40, 40], z=[-20, 20]),
         E("HeadTop", "Head", [0, 0.170, 0.020])]
    r = right_side(hand_scale)
    j += [mirror(x) for x in r] + r
    legs = legs_right()
    j += [mirror(x) for x in legs] + legs
    return j


def fmt(v):
    return "[" + ", ".join(f"{c:.6g}" if abs(c) > 1e-12 else "0" for c in v) + "]"


def write_skeleton(path, name, description, hand_scale):
    lines = [f"# Generated by configs/generate_actor_configs.py; edit that script, not this file.",
             f"# {description}",
             "# Frame: +Y up, +Z forward (the actor faces +Z), +X = actor's left; rest pose = T-pose, palms down.",
             "# offset: position of the joint in its parent's frame at rest (metres).",
             "# rotation_order: BVH channel order; 'ZYX' means parent_from_joint rotation = orient * Rz * Ry * Rx.",
             "# limits: per-axis [min, max] in degrees (a locked axis has min == max == 0).",
             "# orient: optional rest rotation of the joint frame, quaternion [w, x, y, z].",
             f"name: {name}",
             "units: {length: m, angle: deg}",
             "joints:"]
    for jt in skeleton(hand_scale):
        if jt.get("end"):
            continue
        lines.append(f"  - name: {jt['name']}")
        lines.append(f"    parent: {jt['parent'] if jt['parent'] else '~'}")
        lines.append(f"    offset: {fmt(jt['offset'])}")
        lines.append(f"    rotation_order: {jt['order']}")
        lim = jt["limits"]
        lines.append(f"    limits: {{x: {fmt(lim['x'])}, y: {fmt(lim['y'])}, z: {fmt(lim['z'])}}}")
        if jt["orient"] is not None:
            lines.append(f"    orient: {fmt(jt['orient'])}")
    lines.append("end_sites:")
    for jt in skeleton(hand_scale):
        if not jt.get("end"):
            continue
        lines.append(f"  - {{name: {jt['name']}, parent: {jt['parent']}, offset: {fmt(jt['offset'])}}}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


# Sensor frames: x along the segment towards its distal end, z out of the skin
# (the LIBERTY sensor's flat face lies on the nail / back of the hand).
def fingertip_sensor(side, finger, hand_scale):
    if finger == "Thumb":
        L = THUMB_LENGTHS[2] * hand_scale
    else:
        L = FINGERS[finger][1][2] * hand_scale
    sgn = -1 if side == "Right" else 1
    # Centre of the nail: 55% along the distal segment, 9 mm above the bone axis on the
    # nail side (+y in every finger frame, thumb included).
    t = [sgn * 0.55 * L, 0.009 * hand_scale, 0.0]
    x, y, z = frame_from_x_z([sgn, 0, 0], [0, 1, 0])
    return f"{side}Hand{finger}3", t, quat_from_axes(x, y, z)


def surface_sensor(segment, t, x_axis, z_axis):
    x, y, z = frame_from_x_z(x_axis, z_axis)
    return segment, t, quat_from_axes(x, y, z)


def hand_sensors(side, first_station):
    s = []
    st = first_station
    for f in ["Thumb", "Index", "Middle", "Ring", "Pinky"]:
        seg, t, q = fingertip_sensor(side, f, 1.0)
        s.append((st, f"{side.lower()}_{f.lower()}_tip", seg, t, q)); st += 1
    sgn = -1 if side == "Right" else 1
    seg, t, q = surface_sensor(f"{side}Hand", [sgn * 0.050, 0.025, 0.0], [sgn, 0, 0], [0, 1, 0])
    s.append((st, f"{side.lower()}_hand_back", seg, t, q))
    return s


def write_marker_set(path, name, description, sensors):
    lines = ["# Generated by configs/generate_actor_configs.py; edit that script, not this file.",
             f"# {description}",
             "# station: LIBERTY station number (1-16). segment: skeleton joint the sensor is taped to.",
             "# segment_from_sensor: sensor pose in the segment (joint) frame; translation in metres,",
             "# rotation as quaternion [w, x, y, z]. Sensor x points distally, sensor z out of the skin.",
             f"name: {name}",
             "skeleton: adult",
             "sensors:"]
    for st, nm, seg, t, q in sensors:
        lines.append(f"  - station: {st}")
        lines.append(f"    name: {nm}")
        lines.append(f"    segment: {seg}")
        lines.append(f"    segment_from_sensor: {{translation: {fmt(t)}, rotation: {fmt(q)}}}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def main():
    write_skeleton(os.path.join(HERE, "skeletons", "adult.yaml"), "adult",
                   "Adult actor of ~1.75 m with full hands (HumanIK/FBX joint names).", 1.0)
    write_skeleton(os.path.join(HERE, "skeletons", "small_hands.yaml"), "small_hands",
                   "Same body as adult.yaml with hands and fingers scaled by 0.85 (small-handed actor).", 0.85)
    two = hand_sensors("Right", 1) + hand_sensors("Left", 7)
    write_marker_set(os.path.join(HERE, "marker_sets", "intricate_two_hand.yaml"), "intricate_two_hand",
                     "Two-hand set (seed paper, Fig. 5 left): a sensor on each distal phalanx + back of each hand.", two)
    body = hand_sensors("Right", 1)
    body.append((7, "head", *surface_sensor("Head", [0.0, 0.120, -0.060], [1, 0, 0], [0, 0.6, -0.8])))
    body.append((8, "torso", *surface_sensor("Spine1", [0.0, 0.120, 0.110], [1, 0, 0], [0, 0, 1])))
    body.append((9, "left_forearm", *surface_sensor("LeftForeArm", [0.180, 0.035, 0.0], [1, 0, 0], [0, 1, 0])))
    body.append((10, "left_hand_back", *surface_sensor("LeftHand", [0.050, 0.025, 0.0], [1, 0, 0], [0, 1, 0])))
    body.append((11, "left_foot", *surface_sensor("LeftFoot", [0.0, -0.030, 0.070], [0, 0, 1], [0, 1, 0.4])))
    body.append((12, "right_foot", *surface_sensor("RightFoot", [0.0, -0.030, 0.070], [0, 0, 1], [0, 1, 0.4])))
    write_marker_set(os.path.join(HERE, "marker_sets", "full_body.yaml"), "full_body",
                     "Full-body set (seed paper, Fig. 5 right): right hand as the two-hand set, plus head, "
                     "torso, left forearm, left hand and both feet.", body)


if __name__ == "__main__":
    main()
