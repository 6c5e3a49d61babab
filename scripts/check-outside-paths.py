#!/usr/bin/env python3
"""Fails when a file of the repository refers to a path outside it.

A user's machine has only the repository: a test, script, help text or README example that reads
`../something` beside the checkout, or an absolute path on the developer's machine, works for its
author and fails for everyone else. This check reads every tracked text file (every file under the
root when it is not a git checkout) and reports, one line each as FILE:LINE: PATH, every

  * relative path whose leading `../` climb out of the repository: it is fine only where it
    names an existing file or folder of the repository from the file's own folder (an include,
    a link between documents), or stays inside when read from the repository root (where the
    commands, scripts and examples run), and
  * absolute path into a home or work folder (/home/..., /root/..., /work/..., /Users/...).

Exit 0 when there are none, 1 when there are, 2 on bad usage.
  python3 scripts/check-outside-paths.py [--root DIR]
  python3 scripts/check-outside-paths.py --self-test   # shows that it catches a deliberate one
"""
import argparse
import os
import re
import subprocess
import sys
import tempfile

# `../` climbs followed by a path, in any language's quoting; and absolute home/work paths.
# A climb may follow a variable that names the repository (`${PROJECT_SOURCE_DIR}/../x`, `$(pwd)/../x`,
# `DIR "/../x"`).
RELATIVE = re.compile(r'(?:(?<=[)}"]/)|(?<![\w./-]))((?:\.\./)+[\w.-][\w./-]*)')
ABSOLUTE = re.compile(r"(?<![\w.-])(/(?:home|root|work|Users)/[\w.-][\w./-]*)")
BINARY_SNIFF = 8192


def tracked_files(root):
    try:
        out = subprocess.run(["git", "-C", root, "ls-files", "-z"], check=True, capture_output=True).stdout
        if out:
            return [f for f in out.decode().split("\0") if f]
    except (OSError, subprocess.CalledProcessError):
        pass
    files = []
    for top, dirs, names in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith(".") and d not in ("build", "out")]
        files += [os.path.relpath(os.path.join(top, n), root) for n in names]
    return sorted(files)


def inside(root, path):
    root = os.path.realpath(root)
    return os.path.commonpath([root, os.path.realpath(path)]) == root


def findings(root):
    root = os.path.realpath(root)
    # This file names the patterns it looks for.
    me = os.path.realpath(__file__)
    for rel in tracked_files(root):
        path = os.path.join(root, rel)
        if os.path.realpath(path) == me or not os.path.isfile(path):
            continue
        with open(path, "rb") as f:
            data = f.read()
        if b"\0" in data[:BINARY_SNIFF]:
            continue
        text = data.decode("utf-8", errors="replace")
        folder = os.path.dirname(path)
        for number, line in enumerate(text.splitlines(), 1):
            for m in RELATIVE.finditer(line):
                ref = m.group(1)
                near = os.path.join(folder, ref)
                if not ((inside(root, near) and os.path.exists(near)) or inside(root, os.path.join(root, ref))):
                    yield rel, number, ref
            for m in ABSOLUTE.finditer(line):
                yield rel, number, m.group(1)


def check(root):
    bad = list(findings(root))
    for rel, number, ref in bad:
        print(f"{rel}:{number}: refers to {ref}, outside the repository")
    if bad:
        print(f"check-outside-paths: {len(bad)} reference(s) outside {root}; copy what they need into the repository",
              file=sys.stderr)
    return 1 if bad else 0


def self_test():
    """A repository with one deliberate outside reference fails, naming it; without it, passes."""
    up = "../" + "sibling"  # a folder beside the checkout (spelt in two pieces so that this file has none)
    with tempfile.TemporaryDirectory() as tmp:
        repo = os.path.join(tmp, "repo")
        os.makedirs(os.path.join(repo, "tests", "data"))
        os.makedirs(os.path.join(repo, "core"))
        open(os.path.join(repo, "core", "x.hpp"), "w").close()
        with open(os.path.join(repo, "tests", "data", "model.cahv"), "w") as f:
            f.write("C = 0 0 0\n")
        good = os.path.join(repo, "tests", "a_test.cpp")
        with open(good, "w") as f:
            f.write('#include "../core/x.hpp"\nconst char* model = "data/model.cahv";\nauto m = "../tests/data/model.cahv";\n')
        bad = os.path.join(repo, "scripts.sh")
        with open(bad, "w") as f:
            f.write(f"#!/bin/sh\nF={up}/ref/flight-models\n")
        found = list(findings(repo))
        if found != [("scripts.sh", 2, f"{up}/ref/flight-models")]:
            print(f"self-test: expected one finding at scripts.sh:2, got {found}", file=sys.stderr)
            return 1
        os.remove(bad)
        with open(os.path.join(repo, "tests", "c_test.cpp"), "w") as f:
            f.write(f'const char* dir = "{up}/ref/flight-models";\nauto d = SRC "/{up}";\n'
                    f'set(D "${{PROJECT_SOURCE_DIR}}/{up}")\n')
        found = list(findings(repo))
        if [(f, n) for f, n, _ in found] != [("tests/c_test.cpp", 1), ("tests/c_test.cpp", 2), ("tests/c_test.cpp", 3)]:
            print(f"self-test: expected findings at tests/c_test.cpp:1-3, got {found}", file=sys.stderr)
            return 1
        os.remove(os.path.join(repo, "tests", "c_test.cpp"))
        with open(os.path.join(repo, "README.md"), "w") as f:
            f.write("Data in /work/main/data.\n")
        found = list(findings(repo))
        if found != [("README.md", 1, "/work/main/data.")]:
            print(f"self-test: expected one finding at README.md:1, got {found}", file=sys.stderr)
            return 1
        os.remove(os.path.join(repo, "README.md"))
        if list(findings(repo)):
            print("self-test: a clean repository was reported", file=sys.stderr)
            return 1
    print("self-test: deliberate references beside the checkout and a /work path were caught; a clean tree passed")
    return 0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    parser.add_argument("--self-test", action="store_true")
    try:
        args = parser.parse_args()
    except SystemExit:
        return 2
    if args.self_test:
        return self_test()
    if not os.path.isdir(args.root):
        print(f"check-outside-paths: --root {args.root}: not a folder", file=sys.stderr)
        return 2
    return check(args.root)


if __name__ == "__main__":
    sys.exit(main())
