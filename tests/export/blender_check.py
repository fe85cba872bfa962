# Imports an exported take (or a BVH) into Blender and writes what Blender saw
# as JSON, for the export tests to compare with what closecap wrote.
#
#   blender -b --factory-startup --python-exit-code 1 --python tests/export/blender_check.py -- \
#       (--glb FILE.glb | --fbx FILE.fbx | --bvh FILE.bvh) --out RESULT.json \
#       [--fps FPS] [--sample-frames 0,120,240] [--joints A,B,C] [--objects X,Y]
#
# Written for Blender 3.4 on Debian 12 (package `blender`, scripts/install_deps.sh).
# Importers are run with their defaults. Their frame conventions (recorded in
# RESULT.json as "frame_of_time_zero"):
#   glTF: frame = t * scene.render.fps (t = 0 -> frame 0); the importer reads
#         scene.render.fps, so --fps is set before importing.
#   FBX:  the importer replaces scene fps with the file's (round(fps), fps_base
#         = round(fps) / fps) and adds anim_offset = 1: t = 0 -> frame 1.
#   BVH:  BVH frame i -> scene frame 1 + i (frame_start = 1, no fps scaling).
#
# RESULT.json:
#   {"mode", "file", "blender_version", "requested_fps", "fps", "fps_base",
#    "frame_of_time_zero", "scene_frame_range",
#    "armatures": [{"name", "num_bones", "bones": [...], "bone_parents": {bone: parent|null},
#                   "action", "action_frame_range", "num_keyframe_times", "animated_bones"}],
#    "meshes": [{"name", "num_vertices", "num_polygons", "num_vertex_groups",
#                "num_weighted_vertices", "armature_modifier": armature object name|null,
#                "parent"}],
#    "objects": [{"name", "type", "parent"}],
#    "actions": [{"name", "frame_range", "num_fcurves", "num_keyframe_times", "users"}],
#    "samples": [{"frame", "time_s", "joints": {A: [x,y,z]|null}, "objects": {X: [x,y,z]|null}}],
#    "joint_names": {A: matched bone name|null}, "object_names": {X: matched object name|null}}
# Positions are metres in Blender's z-up world. A joint's position is its pose
# bone's head (armature.matrix_world @ pbone.head); an object's is
# matrix_world.translation. Joints are matched by exact bone name, else by a
# unique bone name starting with the requested one; objects by exact name, else
# the shortest object name starting with the requested one (importers may add a
# suffix such as ".001"). On failure RESULT.json holds {"error": ...}
# and the exit status is 1 (pass --python-exit-code 1 so that an uncaught
# error in Blender itself also fails).

# --- Blender 3.4 / Debian 12 shims: must run before the importers load. ---
import builtins

import numpy as np

if "bool" not in np.__dict__:  # numpy 1.24 removed the np.bool alias (glTF importer uses it)
    np.bool = bool

_builtin_open = builtins.open


def _open_without_U(file, mode="r", *args, **kwargs):
    # Python 3.11 rejects mode 'rU' (io_anim_bvh opens BVH files with it).
    if isinstance(mode, str) and "U" in mode:
        mode = mode.replace("U", "") or "r"
    return _builtin_open(file, mode, *args, **kwargs)


builtins.open = _open_without_U
# --- end of shims ---

import argparse
import json
import math
import os
import sys
import traceback

import bpy


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="blender_check.py")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--glb", help="glTF 2.0 file (.glb or .gltf)")
    src.add_argument("--fbx", help="FBX file")
    src.add_argument("--bvh", help="BVH file")
    p.add_argument("--out", required=True, help="RESULT.json")
    p.add_argument("--fps", type=float, default=None,
                   help="scene fps set before importing (glTF converts seconds to frames with it)")
    p.add_argument("--sample-frames", default="",
                   help="comma-separated scene frames (may be fractional); default: the first and "
                        "last frame of the armatures' actions")
    p.add_argument("--joints", default="", help="comma-separated bone names")
    p.add_argument("--objects", default="", help="comma-separated object names (prefix match)")
    return p.parse_args(argv)


def split_list(s):
    return [x.strip() for x in s.split(",") if x.strip()]


def vec(v):
    return [float(v[0]), float(v[1]), float(v[2])]


def reset_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # Delete anything an empty factory scene may still hold.
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)


def set_fps(scene, fps):
    # scene.render.fps is an integer: a fractional rate goes through fps_base.
    rounded = max(1, int(round(fps)))
    scene.render.fps = rounded
    scene.render.fps_base = rounded / fps


def import_file(args):
    if args.glb:
        path, op, mode, t0 = args.glb, bpy.ops.import_scene.gltf, "gltf", 0.0
    elif args.fbx:
        path, op, mode, t0 = args.fbx, bpy.ops.import_scene.fbx, "fbx", 1.0
    else:
        path, op, mode, t0 = args.bvh, bpy.ops.import_anim.bvh, "bvh", 1.0
    if not os.path.isfile(path):
        raise FileNotFoundError(path)
    result = op(filepath=os.path.abspath(path))
    if "FINISHED" not in result:
        raise RuntimeError(f"{mode} import returned {sorted(result)}")
    return mode, os.path.abspath(path), t0


def keyframe_times(action):
    times = set()
    for fc in action.fcurves:
        co = [0.0] * (2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", co)
        times.update(round(t, 4) for t in co[0::2])
    return times


def action_users(action):
    users = []
    for obj in bpy.data.objects:
        ad = obj.animation_data
        if not ad:
            continue
        if ad.action == action or any(s.action == action for t in ad.nla_tracks for s in t.strips):
            users.append(obj.name)
    return users


def describe_armature(arm):
    bones = [b.name for b in arm.data.bones]
    out = {
        "name": arm.name,
        "num_bones": len(bones),
        "bones": bones,
        "bone_parents": {b.name: (b.parent.name if b.parent else None) for b in arm.data.bones},
        "action": None,
        "action_frame_range": None,
        "num_keyframe_times": 0,
        "animated_bones": 0,
    }
    action = arm.animation_data.action if arm.animation_data else None
    if action:
        out["action"] = action.name
        out["action_frame_range"] = [float(action.frame_range[0]), float(action.frame_range[1])]
        out["num_keyframe_times"] = len(keyframe_times(action))
        animated = set()
        for fc in action.fcurves:
            if fc.data_path.startswith('pose.bones["'):
                animated.add(fc.data_path.split('"')[1])
        out["animated_bones"] = len(animated)
    return out


def describe_mesh(obj):
    me = obj.data
    weighted = sum(1 for v in me.vertices if any(g.weight > 0.0 for g in v.groups))
    arm_mod = next((m for m in obj.modifiers if m.type == "ARMATURE"), None)
    return {
        "name": obj.name,
        "num_vertices": len(me.vertices),
        "num_polygons": len(me.polygons),
        "num_vertex_groups": len(obj.vertex_groups),
        "num_weighted_vertices": weighted,
        "armature_modifier": (arm_mod.object.name if arm_mod and arm_mod.object else
                              ("" if arm_mod else None)),
        "parent": obj.parent.name if obj.parent else None,
    }


def match_joints(armatures, names):
    """name -> (armature object, bone name) or None."""
    found = {}
    for name in names:
        hit = None
        for arm in armatures:
            if name in arm.pose.bones:
                hit = (arm, name)
                break
        if hit is None:
            cands = [(arm, b.name) for arm in armatures for b in arm.pose.bones if b.name.startswith(name)]
            if len(cands) == 1:
                hit = cands[0]
        found[name] = hit
    return found


def match_objects(names):
    found = {}
    for name in names:
        obj = bpy.data.objects.get(name)
        if obj is None:
            cands = sorted((o for o in bpy.data.objects if o.name.startswith(name)),
                           key=lambda o: (len(o.name), o.name))
            obj = cands[0] if cands else None
        found[name] = obj
    return found


def main():
    args = parse_args()
    result = {"blender_version": bpy.app.version_string, "requested_fps": args.fps}
    try:
        reset_scene()
        scene = bpy.context.scene
        if args.fps is not None:
            set_fps(scene, args.fps)
        mode, path, t0 = import_file(args)
        scene = bpy.context.scene
        result.update({
            "mode": mode,
            "file": path,
            "fps": scene.render.fps,
            "fps_base": scene.render.fps_base,
            "frame_of_time_zero": t0,
            "scene_frame_range": [scene.frame_start, scene.frame_end],
        })

        armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
        result["armatures"] = [describe_armature(a) for a in armatures]
        result["meshes"] = [describe_mesh(o) for o in bpy.data.objects if o.type == "MESH"]
        result["objects"] = [{"name": o.name, "type": o.type, "parent": o.parent.name if o.parent else None}
                             for o in bpy.data.objects]
        result["actions"] = [{
            "name": a.name,
            "frame_range": [float(a.frame_range[0]), float(a.frame_range[1])],
            "num_fcurves": len(a.fcurves),
            "num_keyframe_times": len(keyframe_times(a)),
            "users": action_users(a),
        } for a in bpy.data.actions]

        if args.sample_frames:
            frames = [float(f) for f in split_list(args.sample_frames)]
        else:
            ranges = [a["action_frame_range"] for a in result["armatures"] if a["action_frame_range"]]
            frames = sorted({r[0] for r in ranges} | {r[1] for r in ranges})
        joints = match_joints(armatures, split_list(args.joints))
        objects = match_objects(split_list(args.objects))
        result["joint_names"] = {k: (v[1] if v else None) for k, v in joints.items()}
        result["object_names"] = {k: (v.name if v else None) for k, v in objects.items()}

        samples = []
        for f in frames:
            whole = math.floor(f)
            scene.frame_set(int(whole), subframe=f - whole)
            depsgraph = bpy.context.evaluated_depsgraph_get()
            sample = {"frame": f, "time_s": (f - t0) * scene.render.fps_base / scene.render.fps,
                      "joints": {}, "objects": {}}
            for name, hit in joints.items():
                if hit is None:
                    sample["joints"][name] = None
                    continue
                arm = hit[0].evaluated_get(depsgraph)
                sample["joints"][name] = vec(arm.matrix_world @ arm.pose.bones[hit[1]].head)
            for name, obj in objects.items():
                sample["objects"][name] = (vec(obj.evaluated_get(depsgraph).matrix_world.translation)
                                           if obj else None)
            samples.append(sample)
        result["samples"] = samples
        status = 0
    except Exception:
        result["error"] = traceback.format_exc()
        sys.stderr.write(result["error"])
        status = 1
    with _builtin_open(args.out, "w") as f:
        json.dump(result, f, indent=1)
        f.write("\n")
    if status:
        sys.exit(status)


main()
