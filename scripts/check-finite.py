#!/usr/bin/env python3
"""Fails when an output folder holds a number that is not finite.

Degenerate geometry must end in a clear error or status, never in a NaN or an infinity in an
output file (docs/errors.md, "Degenerate geometry"). This check reads every .json and .csv file
under the folders given (`make demo` runs it over out/demo/) and reports, one line each as
FILE:WHERE: WHAT,

  * in JSON: the literals NaN, Infinity and -Infinity (Python's json module would accept them;
    no JSON writer should emit them), a number too large for a double (it reads as inf), a
    string that spells a non-finite number ("nan", "-inf", "Infinity"), and a null: the
    project's JSON writer (nlohmann::json) silently writes a NaN as null, so a null counts too,
    unless it is where a null means "no value" (the rules below, or --allow-null KEY);
  * in CSV: a field that reads as a non-finite number ("nan", "inf", "-Infinity", "1e999"), and an
    empty field where its row needs a number (the project's CSV writers write a NaN as an empty
    field): u, v of a prediction whose status is ok or of a visible truth row, a target's left
    point (_required_fields).

Exit 0 when there are none, 1 when there are, 2 on bad usage.
  python3 scripts/check-finite.py DIR... [--allow-null KEY ...]
  python3 scripts/check-finite.py --self-test   # shows that it catches each kind
"""
import argparse
import csv
import json
import math
import os
import re
import sys
import tempfile

# Where a null means "no value" in the project's outputs, and only there. A statistic over no
# sample is null when its object says it counted none (n_scored or n is 0); the share of flagged
# failures when there was no failure; a truth feature's uv when it is not in the frame (behind the
# camera or outside the image); an input that was not given (a campaign without --cal or --scene,
# and so without a hash of it; an approach given --target ID has no --target-xyz); the stereo time
# of a method that runs no stereo. A null anywhere else fails.
def _counted_none(obj):
    n = obj.get("n_scored", obj.get("n"))
    return n == 0


DOCUMENTED_NULLS = {
    **{k: _counted_none for k in ("median", "p95", "median_px", "p95_px", "max_px", "bias_px", "rms_px", "sigma_px")},
    "flagged_share": lambda obj: obj.get("n_failures") == 0,
    "uv": lambda obj: obj.get("in_frame") is False,
    "cal": lambda obj: True,
    "scene": lambda obj: True,
    "cal_hash": lambda obj: obj.get("cal") is None,
    "target_xyz": lambda obj: isinstance(obj.get("target"), str),
    "stereo_ms": lambda obj: True,
}

NON_FINITE_TEXT = re.compile(r"^\s*[+-]?(nan|inf|infinity)\s*$", re.IGNORECASE)


def scan_json(path, allow_null, out):
    def constant(name):
        raise ValueError(f"the literal {name}")

    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f, parse_constant=constant)
    except ValueError as e:
        out.append(f"{path}: {e}")
        return

    def walk(v, where, key, parent=None):
        if v is None:
            rule = allow_null.get(key)
            if not (rule and isinstance(parent, dict) and rule(parent)):
                out.append(f"{path}:{where or '/'}: null (a NaN written by nlohmann::json?)")
        elif isinstance(v, float):
            if not math.isfinite(v):
                out.append(f"{path}:{where}: {v}")
        elif isinstance(v, str):
            if NON_FINITE_TEXT.match(v):
                out.append(f"{path}:{where}: the string {v!r}")
        elif isinstance(v, dict):
            for k, x in v.items():
                walk(x, f"{where}/{k}", k, v)
        elif isinstance(v, list):
            for i, x in enumerate(v):
                walk(x, f"{where}[{i}]", key, parent)

    walk(doc, "", None)


# Empty CSV fields mean "no value", and the project's CSV writers write a non-finite number as an
# empty field: so an empty field where the row says there must be a value is a NaN that leaked.
# Per header column: the columns that must hold a number when the row's condition holds.
def _required_fields(header):
    h = {name.strip(): k for k, name in enumerate(header)}
    rules = []
    if "status" in h and "u" in h and "v" in h:  # a handoff method's predictions: ok rows have u, v
        rules.append((lambda row: row[h["status"]].strip() == "ok", ("u", "v"), "status ok"))
    if "visible" in h and "u" in h and "v" in h:  # the handoff truth: visible rows have u, v
        rules.append((lambda row: row[h["visible"]].strip() == "1", ("u", "v"), "visible 1"))
    if "left_u" in h and "left_v" in h:  # the handoff inputs: the current left point, always
        rules.append((lambda row: True, ("left_u", "left_v"), "every target"))
    return h, rules


def scan_csv(path, out):
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        header, rules = None, []
        for line, row in enumerate(csv.reader(f), start=1):
            if header is None:
                header = row
                cols, rules = _required_fields(header)
            else:
                for cond, names, why in rules:
                    try:
                        if cond(row):
                            for name in names:
                                if row[cols[name]].strip() == "":
                                    out.append(f"{path}:{line}: {name}: empty where {why} needs a number")
                    except IndexError:
                        pass  # a short row: the readers refuse it; not this check's business
            for col, field in enumerate(row, start=1):
                text = field.strip()
                bad = bool(NON_FINITE_TEXT.match(text))
                if not bad:
                    try:
                        bad = not math.isfinite(float(text))
                    except ValueError:
                        pass
                if bad:
                    out.append(f"{path}:{line}: column {col}: {field!r}")


def scan(dirs, allow_null):
    out, files = [], 0
    for d in dirs:
        for top, subdirs, names in os.walk(d):
            subdirs.sort()
            for n in sorted(names):
                p = os.path.join(top, n)
                if n.endswith(".json"):
                    scan_json(p, allow_null, out)
                elif n.endswith(".csv"):
                    scan_csv(p, out)
                else:
                    continue
                files += 1
    return out, files


def self_test():
    cases = {
        "nan.json": ('{"a": NaN}', True),
        "inf.json": ('{"a": [1, -Infinity]}', True),
        "huge.json": ('{"a": 1e999}', True),
        "null.json": ('{"rms_px": null, "n_scored": 3}', True),
        "null_uv.json": ('{"features": [{"uv": null, "in_frame": true}]}', True),
        "empty.json": ('{"rms_px": null, "n_scored": 0, "features": [{"uv": null, "in_frame": false}]}', False),
        "text.json": ('{"a": "-inf"}', True),
        "nan.csv": ("item,x\na,nan\n", True),
        "huge.csv": ("item,x\na,1e999\n", True),
        "fine.json": ('{"a": 1.5, "name": "infinite loop", "b": [0, -1e300]}', False),
        "fine.csv": ("item,x\ninformation,1e-300\n", False),
        "ok_without_u.csv": ("target,camera,u,v,status,score,time_us\na,navcam_left,,1,ok,0.9,\n", True),
        "failed_without_u.csv": ("target,camera,u,v,status,score,time_us\na,navcam_left,,,low_score,,\n", False),
        "visible_without_v.csv": ("target,camera,u,v,visible\na,navcam_left,1,,1\n", True),
        "hidden_without_uv.csv": ("target,camera,u,v,visible\na,navcam_left,,,0\n", False),
        "target_without_left.csv": ("target,kind,left_u,left_v,right_u,right_v\na,rock,,2,,\n", True),
    }
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name, (text, expect) in cases.items():
            d = os.path.join(tmp, name.replace(".", "_"))
            os.makedirs(d)
            with open(os.path.join(d, name), "w") as f:
                f.write(text)
            found, _ = scan([d], DOCUMENTED_NULLS)
            if bool(found) != expect:
                print(f"self-test: {name}: expected {'a finding' if expect else 'none'}, got {found}", file=sys.stderr)
                ok = False
        d = os.path.join(tmp, "null_json")
        found, _ = scan([d], {"rms_px": lambda obj: True})
        if found:
            print(f"self-test: an allowed null was reported: {found}", file=sys.stderr)
            ok = False
    print("self-test: " + ("every kind caught, the finite files passed" if ok else "FAILED"))
    return 0 if ok else 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="*")
    ap.add_argument("--allow-null", action="append", default=[], metavar="KEY")
    ap.add_argument("--self-test", action="store_true")
    a = ap.parse_args()
    if a.self_test:
        return self_test()
    if not a.dirs:
        ap.print_usage(sys.stderr)
        return 2
    for d in a.dirs:
        if not os.path.isdir(d):
            print(f"check-finite: {d}: not a folder", file=sys.stderr)
            return 2
    found, files = scan(a.dirs, {**DOCUMENTED_NULLS, **{k: (lambda obj: True) for k in a.allow_null}})
    for f in found:
        print(f)
    print(f"check-finite: {files} JSON and CSV files, {len(found)} non-finite values", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
