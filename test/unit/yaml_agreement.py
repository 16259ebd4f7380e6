#!/usr/bin/python3
"""Compares what the package's C++ loaders read from YAML files with what yaml.safe_load reads.

Usage: yaml_agreement.py MANIFEST.json
MANIFEST: a list of {"file": PATH, "kind": "rig"|"colours"|"layout"|"landmarks", "values": ...},
the values being what the C++ loader read, in the file's own structure. Prints every
disagreement and exits 1 if there is any, else prints "N files agree" and exits 0.

Where a loader derives its values (mirror planes are normalised, colour samples scaled to unit
length), the same derivation is applied to Python's values, and those are compared to 1e-12.
"""
import json
import math
import sys

import yaml

TOLERANCE = 1e-12


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def compare(path, cpp, py, where, problems, tolerance=0.0):
    """Appends to problems each place where the two values differ."""
    if isinstance(cpp, dict):
        if not isinstance(py, dict):
            problems.append(f"{path}: {where}: C++ read a map, Python {py!r}")
            return
        for key in sorted(set(cpp) | set(py)):
            if key not in py:
                problems.append(f"{path}: {where}{key}: C++ read {cpp[key]!r}, Python nothing")
            elif key not in cpp:
                problems.append(f"{path}: {where}{key}: Python read {py[key]!r}, C++ nothing")
            else:
                compare(path, cpp[key], py[key], f"{where}{key}.", problems, tolerance)
    elif isinstance(cpp, list):
        if not isinstance(py, list) or len(py) != len(cpp):
            problems.append(f"{path}: {where}: C++ read {cpp!r}, Python {py!r}")
            return
        for i, (a, b) in enumerate(zip(cpp, py)):
            compare(path, a, b, f"{where}[{i}].", problems, tolerance)
    elif is_number(cpp):
        if not is_number(py):
            problems.append(f"{path}: {where}: C++ read the number {cpp!r}, Python {py!r}")
        elif abs(cpp - py) > tolerance * max(1.0, abs(cpp)):
            problems.append(f"{path}: {where}: C++ read {cpp!r}, Python {py!r}")
    elif cpp != py or type(cpp) is not type(py):
        problems.append(f"{path}: {where}: C++ read {cpp!r}, Python {py!r}")


def unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v]


def expected_rig(py):
    """The loader's values: defaults filled in, mirror planes normalised as MirrorPlane does."""
    cam = dict(py["camera"])
    cam.setdefault("frame_id", "camera_optical_frame")
    cam.setdefault("distortion_model", "plumb_bob")
    mirrors = {}
    for side, m in py["mirrors"].items():
        n = m["normal"]
        length = math.sqrt(sum(x * x for x in n))
        normal = [x / length for x in n]
        distance = m["distance"] / length
        off = sum(a * b for a, b in zip(normal, m["centre"])) + distance
        centre = [c - off * a for c, a in zip(m["centre"], normal)]
        mirrors[side] = dict(m, normal=normal, distance=distance, centre=centre)
    return dict(py, camera=cam, mirrors=mirrors)


def main():
    with open(sys.argv[1]) as f:
        manifest = json.load(f)
    problems = []
    for entry in manifest:
        path, kind, cpp = entry["file"], entry["kind"], entry["values"]
        try:
            with open(path) as f:
                py = yaml.safe_load(f)
        except yaml.YAMLError as e:
            problems.append(f"{path}: Python cannot read it: {e}".replace("\n", " "))
            continue
        if not isinstance(py, dict):
            problems.append(f"{path}: Python read {py!r}, not a map")
            continue
        exact, derived = {}, {}
        if kind == "rig":
            py = expected_rig(py)
            derived = {"mirrors": py.pop("mirrors")}
            exact = py
            cpp = dict(cpp)
            cpp_derived = {"mirrors": cpp.pop("mirrors")}
        elif kind == "colours":
            derived = {"classes": [dict(c, samples=[unit(s) for s in c["samples"]]) for c in py["classes"]]}
            cpp_derived, cpp = cpp, {}
        elif kind == "layout":
            py.setdefault("frame_id", "head")
            for m in py.get("markers", []):
                m.setdefault("head", 0)
                if "name" not in m and "id" in m:
                    m["name"] = f"m{m['id']}"
            exact = py
            cpp_derived = {}
        elif kind == "landmarks":
            exact = py
            cpp_derived = {}
        else:
            problems.append(f"{path}: unknown kind {kind!r}")
            continue
        compare(path, cpp, exact, "", problems)
        compare(path, cpp_derived, derived, "", problems, TOLERANCE)
    for p in problems:
        print(p)
    if problems:
        print(f"{len(problems)} disagreements in {len(manifest)} files")
        return 1
    print(f"{len(manifest)} files agree")
    return 0


if __name__ == "__main__":
    sys.exit(main())
