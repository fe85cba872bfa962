#!/usr/bin/env python3
"""The database configs must carry only what an operator knows (issue 12): no value may come from a session's
gt/ folder.

    config_leak_test.py --configs DIR --sessions SAMPLE_SESSIONS_DIR [--scenes SCENES_DIR]
                        [--generate] [--expect-generated]
    config_leak_test.py --self-test [--sessions ...] [--scenes ...]

Leak check: every number of DIR/*.yaml and DIR/layouts/*.yaml (numeric YAML scalars: the values a stage can
read, not comments or prose) with at least 3 significant
digits (trailing zeros of the printed fraction do not count: 0.150000 has 2) that also occurs in a session's
gt/ (*.json, *.csv, *.yaml, recursively) must also occur in the operator plan (SCENES_DIR/*.yaml); else the
test fails naming the config file, line and value. Numbers compare by absolute value at the config's printed
precision (the gt/plan number rounded to the config number's decimals).
"Occurs in gt/" also covers values derived from the truth's rotations, since a config can carry a gt rotation
in another form: the rotation angle and the z-y-x Euler angles (deg) of every gt quaternion (csv columns
qw,qx,qy,qz and distorted_q*, JSON quaternion_wxyz) and, per station, the angle between its field-calibration
placements (gt/recordings/fieldcal_*/sensors_static.csv: a pole's turn per placement). Derived values
match within 1.5 units of the config's last printed digit.
"Occurs in the plan" also covers the planned floor-marker corners (center_m, yaw_deg, marker_size_m with the
renderer's corner convention, tools/synth/render.cpp MarkerCorners): a layout is a function of the plan.

--generate: first run scripts/make_sample_configs.py into DIR (twice, and require identical bytes).
--expect-generated: also require DIR/sample.yaml and DIR/layouts/*.yaml to equal the generator's output.
Exit 0 when clean, 1 with one line per finding.
"""
import argparse
import glob
import json
import math
import os
import re
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GENERATOR = os.path.join(REPO, "scripts", "make_sample_configs.py")

NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def parse_token(tok):
    """(value, decimals, significant digits) of a printed number."""
    t = tok.lstrip("+-")
    exp = 0
    if "e" in t or "E" in t:
        t, e = re.split("[eE]", t)
        exp = int(e)
    if "." in t:
        whole, frac = t.split(".")
    else:
        whole, frac = t, ""
    frac_trim = frac.rstrip("0")
    digits = (whole + frac_trim).lstrip("0")
    if not frac_trim:
        digits = digits.rstrip("0")  # an integer's trailing zeros are not significant (180: 2 digits)
    return float(tok), max(0, len(frac) - exp), len(digits)


def numbers_of_text(text):
    """[(line number, token)] of every number in the text."""
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        for m in NUMBER.finditer(line):
            out.append((i, m.group(0)))
    return out


def show(path):
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def key(v, d):
    return int(math.floor(abs(v) * 10 ** d + 0.5))


# ---- gt-derived values ------------------------------------------------------------------------------------

def quat_angle_deg(q):
    w = min(1.0, abs(q[0]) / max(1e-12, math.sqrt(sum(c * c for c in q))))
    return math.degrees(2 * math.acos(w))


def quat_zyx_deg(q):
    w, x, y, z = q
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return [math.degrees(a) for a in (yaw, pitch, roll)]


def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw]


def quat_conj(q):
    return [q[0], -q[1], -q[2], -q[3]]


def csv_quaternions(path, header, rows):
    out = []
    for prefix in ("", "distorted_"):
        cols = [prefix + c for c in ("qw", "qx", "qy", "qz")]
        if all(c in header for c in cols):
            idx = [header.index(c) for c in cols]
            for r in rows:
                try:
                    out.append([float(r[i]) for i in idx])
                except (ValueError, IndexError):
                    pass
    return out


def json_quaternions(j, out):
    if isinstance(j, dict):
        for k, v in j.items():
            if "quaternion" in k and isinstance(v, list) and len(v) == 4 and all(isinstance(c, (int, float)) for c in v):
                out.append([float(c) for c in v])
            else:
                json_quaternions(v, out)
    elif isinstance(j, list):
        for v in j:
            json_quaternions(v, out)


class GtIndex:
    """The gt numbers (literal tokens) and the gt-derived values of every session."""

    def __init__(self, sessions_dir):
        self.literal = []   # (token, file)
        self.derived = []   # (value, description)
        for gt in sorted(glob.glob(os.path.join(sessions_dir, "*", "gt"))):
            self._add_gt(gt)
        if not self.literal:
            raise SystemExit("config_leak_test: no gt files under %s/*/gt" % sessions_dir)
        self.derived.sort()
        self.derived_values = [v for v, _ in self.derived]

    def _add_gt(self, gt):
        fieldcal = {}  # station -> [(recording, quaternion)]
        for root, _, files in sorted(os.walk(gt)):
            for f in sorted(files):
                if not f.endswith((".json", ".csv", ".yaml", ".yml")):
                    continue
                path = os.path.join(root, f)
                rel = os.path.relpath(path, os.path.dirname(os.path.dirname(gt)))
                with open(path, encoding="utf-8", errors="replace") as fh:
                    text = fh.read()
                for _, tok in numbers_of_text(text):
                    self.literal.append((tok, rel))
                quats = []
                if f.endswith(".csv"):
                    lines = text.splitlines()
                    if lines:
                        header = lines[0].split(",")
                        rows = [l.split(",") for l in lines[1:] if l]
                        quats = csv_quaternions(path, header, rows)
                        rec = os.path.basename(root)
                        if f == "sensors_static.csv" and rec.startswith("fieldcal_") and "station" in header:
                            si = header.index("station")
                            for r, q in zip(rows, csv_quaternions(path, header, rows)):
                                fieldcal.setdefault(r[si], []).append((rec, q))
                elif f.endswith(".json"):
                    try:
                        json_quaternions(json.loads(text), quats)
                    except ValueError:
                        pass
                for q in quats:
                    self.derived.append((quat_angle_deg(q), "rotation angle of a quaternion in " + rel))
                    for a in quat_zyx_deg(q):
                        self.derived.append((abs(a), "z-y-x Euler angle of a quaternion in " + rel))
        for st, placements in fieldcal.items():
            for i, (ra, qa) in enumerate(placements):
                for rb, qb in placements[i + 1:]:
                    a = quat_angle_deg(quat_mul(qb, quat_conj(qa)))
                    self.derived.append((a, "station %s's turn between %s and %s (%s)" % (st, ra, rb, show(gt))))

    def derived_match(self, v, d):
        import bisect
        tol = 1.5 * 10 ** -d
        i = bisect.bisect_left(self.derived_values, abs(v) - tol)
        if i < len(self.derived_values) and self.derived_values[i] <= abs(v) + tol:
            return self.derived[i][1]
        return None


# ---- the plan ---------------------------------------------------------------------------------------------

def plan_values(scenes_dir):
    """(literal tokens, derived values) of the operator plan."""
    literal, derived = [], []
    try:
        import yaml
    except ImportError:
        yaml = None
    for path in sorted(glob.glob(os.path.join(scenes_dir, "*.yaml"))):
        with open(path, encoding="utf-8") as f:
            text = f.read()
        literal += [tok for _, tok in numbers_of_text(text)]
        if yaml is None:
            continue
        scene = yaml.safe_load(text) or {}
        floor = scene.get("floor", {}) or {}
        h = float(floor.get("marker_size_m", 0.12)) / 2
        for m in floor.get("markers", []) or []:
            c = m.get("center_m", [0, 0, 0])
            yaw = math.radians(float(m.get("yaw_deg", 0)))
            for x, y in ((-h, h), (h, h), (h, -h), (-h, -h)):
                derived += [c[0] + math.cos(yaw) * x - math.sin(yaw) * y, c[1] + math.sin(yaw) * x + math.cos(yaw) * y,
                            c[2]]
    return literal, sorted(abs(v) for v in derived)


# ---- the check --------------------------------------------------------------------------------------------

def yaml_numbers(text, path):
    """[(line, token)] of the numeric scalars (int, float) of a YAML file: values, not prose or comments."""
    import yaml
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        raise SystemExit("config_leak_test: %s: not YAML: %s" % (path, e))
    out, stack = [], [root] if root is not None else []
    while stack:
        n = stack.pop()
        if isinstance(n, yaml.ScalarNode):
            if n.tag in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float") and NUMBER.fullmatch(n.value):
                out.append((n.start_mark.line + 1, n.value))
        elif isinstance(n, yaml.SequenceNode):
            stack.extend(n.value)
        elif isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                stack.extend((k, v))
    return sorted(out)


def config_files(configs_dir):
    return sorted(glob.glob(os.path.join(configs_dir, "*.yaml"))) + \
        sorted(glob.glob(os.path.join(configs_dir, "layouts", "*.yaml")))


def leak_findings(configs_dir, sessions_dir, scenes_dir):
    import bisect
    files = config_files(configs_dir)
    if not files:
        return ["%s: no config files (*.yaml, layouts/*.yaml)" % configs_dir]
    candidates = []  # (file, line, token, value, decimals)
    for path in files:
        with open(path, encoding="utf-8") as f:
            for line, tok in yaml_numbers(f.read(), path):
                v, d, sig = parse_token(tok)
                if sig >= 3:
                    candidates.append((path, line, tok, v, d))
    if not candidates:
        return []
    decimals = {d for *_, d in candidates}
    wanted = {(d, key(v, d)) for *_, v, d in candidates}
    gt = GtIndex(sessions_dir)
    gt_first = {}
    for tok, rel in gt.literal:
        try:
            v = float(tok)
        except ValueError:
            continue
        for d in decimals:
            k = (d, key(v, d))
            if k in wanted and k not in gt_first:
                gt_first[k] = rel
    plan_literal, plan_derived = plan_values(scenes_dir)
    plan_keys = set()
    for tok in plan_literal:
        v = float(tok)
        for d in decimals:
            plan_keys.add((d, key(v, d)))
    findings = []
    for path, line, tok, v, d in candidates:
        k = (d, key(v, d))
        where = gt_first.get(k) or gt.derived_match(v, d)
        if not where:
            continue
        if k in plan_keys:
            continue
        tol = 1.5 * 10 ** -d
        i = bisect.bisect_left(plan_derived, abs(v) - tol)
        if i < len(plan_derived) and plan_derived[i] <= abs(v) + tol:
            continue
        findings.append("%s:%d: %s occurs in gt (%s) but not in the operator plan (%s)" % (
            show(path), line, tok, where, show(scenes_dir)))
    return findings


def run_generator(out_dir):
    r = subprocess.run([sys.executable, GENERATOR, out_dir], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit("config_leak_test: %s failed (%d): %s%s" % (GENERATOR, r.returncode, r.stdout, r.stderr))


def generated_files(d):
    out = {}
    for path in [os.path.join(d, "sample.yaml")] + sorted(glob.glob(os.path.join(d, "layouts", "*.yaml"))):
        if os.path.exists(path):
            with open(path, "rb") as f:
                out[os.path.relpath(path, d)] = f.read()
    return out


def diff_findings(expected_dir, actual_dir, what):
    exp, act = generated_files(expected_dir), generated_files(actual_dir)
    findings = []
    for rel in sorted(set(exp) | set(act)):
        if rel not in act:
            findings.append("%s: %s missing (the generator writes it)" % (os.path.join(actual_dir, rel), what))
        elif rel not in exp:
            findings.append("%s: not written by the generator" % os.path.join(actual_dir, rel))
        elif exp[rel] != act[rel]:
            a, b = exp[rel].decode().splitlines(), act[rel].decode().splitlines()
            n = next((i for i in range(min(len(a), len(b))) if a[i] != b[i]), min(len(a), len(b)))
            findings.append("%s:%d: differs from %s (generator: %r, file: %r)" % (
                os.path.join(actual_dir, rel), n + 1, what, a[n] if n < len(a) else "<end>",
                b[n] if n < len(b) else "<end>"))
    return findings


def self_test(sessions_dir, scenes_dir):
    """The checker must flag a gt value planted in otherwise clean generated configs (a gt quaternion as
    pole_sensor_rotation, a pole turn derived from two gt placements as yaw_deg) and nothing else."""
    with tempfile.TemporaryDirectory() as d:
        run_generator(d)
        gt = sorted(glob.glob(os.path.join(sessions_dir, "*", "gt")))[0]
        rows = {}
        for rec in ("fieldcal_r0c0", "fieldcal_r0c1"):
            with open(os.path.join(gt, "recordings", rec, "sensors_static.csv")) as f:
                lines = f.read().splitlines()
            h = lines[0].split(",")
            r = lines[1].split(",")
            rows[rec] = [float(r[h.index(c)]) for c in ("qw", "qx", "qy", "qz")]
        q0, q1 = rows["fieldcal_r0c0"], rows["fieldcal_r0c1"]
        turn = quat_angle_deg(quat_mul(q1, quat_conj(q0)))
        path = os.path.join(d, "sample.yaml")
        with open(path) as f:
            text = f.read().splitlines()
        at = next(i for i, l in enumerate(text) if l.strip().startswith("pole_spacing_m:")) + 1
        planted = ["      pole_sensor_rotation: [%s]" % ", ".join("%.7f" % v for v in q0),
                   "      planted_yaw_deg: %.4f" % -turn]
        text[at:at] = planted
        with open(path, "w") as f:
            f.write("\n".join(text) + "\n")
        findings = leak_findings(d, sessions_dir, scenes_dir)
        lines = sorted({int(f.split(":")[1]) for f in findings})
        want = [at + 1, at + 2]
        if lines != want or len(findings) < 3:
            print("self-test: expected findings on lines %s of the planted sample.yaml, got:" % want)
            for f in findings:
                print("  " + f)
            return 1
        for f in findings:
            print("self-test (expected): " + f)
        print("config_leak_test: self-test ok (planted gt values flagged, nothing else)")
        return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs")
    ap.add_argument("--sessions", default=os.path.join(REPO, "sample_sessions"))
    ap.add_argument("--scenes", default=os.path.join(REPO, "configs", "scenes"))
    ap.add_argument("--generate", action="store_true")
    ap.add_argument("--expect-generated", action="store_true")
    ap.add_argument("--self-test", action="store_true", help="plant gt values in generated configs: must be flagged")
    a = ap.parse_args()
    if a.self_test:
        return self_test(a.sessions, a.scenes)
    if not a.configs:
        ap.error("--configs is required (unless --self-test)")
    findings = []
    if a.generate:
        run_generator(a.configs)
        with tempfile.TemporaryDirectory() as again:
            run_generator(again)
            findings += diff_findings(again, a.configs, "a second run of the generator (not deterministic)")
    if a.expect_generated:
        with tempfile.TemporaryDirectory() as fresh:
            run_generator(fresh)
            findings += diff_findings(fresh, a.configs, "scripts/make_sample_configs.py's output")
    findings += leak_findings(a.configs, a.sessions, a.scenes)
    for f in findings:
        print(f)
    if findings:
        print("config_leak_test: %d finding(s) in %s" % (len(findings), a.configs))
        return 1
    print("config_leak_test: %s clean (%d config files)" % (a.configs, len(config_files(a.configs))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
