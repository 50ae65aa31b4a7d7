#!/usr/bin/env python3
"""Runs every shell and Python example of README.md, as written, in a fresh clone of the repository.

Every fenced block tagged ``sh``, ``bash``, ``shell`` or ``python`` is an example; other blocks (output, the
layout) are not run. The blocks run in the order of the README, one after another in the same fresh clone
(so a block may use the files an earlier one wrote, as a reader following the README would): shell blocks
with ``bash -euo pipefail``, Python blocks through ``python -c`` from standard input (so that Dask's worker
processes do not run the example again, as they would from a script file). ``codedcam`` and ``python`` are whatever is first on PATH: CI puts the
binaries it built (``target/debug``) and the Python stage's virtual environment there.

A block preceded by an HTML comment ``<!-- ci: skip, REASON -->`` (the line right before its opening fence)
is not run; the script reports it with its reason. The first block that fails stops the run: the script
prints its output and exits 1 naming the block (its line in README.md).

Usage: python3 .ci/readme_examples.py [--readme FILE] [--timeout SECONDS] [--keep]
(the clone is of the committed tree: commit README changes before running it)
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time

LANGS = {"sh": "sh", "bash": "sh", "shell": "sh", "python": "python"}
SKIP = re.compile(r"^\s*<!--\s*ci:\s*skip\s*,?\s*(.*?)\s*-->\s*$")
# Runs the Python code on standard input as an interactive session would: `python -c`, so the main module has
# no file and the worker processes that Dask spawns do not run the example again (with `python -` or a script
# file they would import it).
PY_RUNNER = 'import sys; exec(compile(sys.stdin.read(), "<README example>", "exec"), globals())'
FENCE = re.compile(r"^```\s*([A-Za-z0-9_+-]*)\s*$")


def blocks(text: str):
    """The README's fenced blocks: (line of the opening fence, language, code, skip reason or None)."""
    lines = text.splitlines()
    out = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(1).lower()
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        if j == len(lines):
            raise SystemExit(f"README.md:{start + 1}: a code block is never closed")
        prev = lines[start - 1] if start > 0 else ""
        skip = SKIP.match(prev)
        if lang in LANGS:
            out.append((start + 1, LANGS[lang], "\n".join(lines[start + 1:j]) + "\n",
                        skip.group(1) or "no reason given" if skip else None))
        i = j + 1
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = pathlib.Path(__file__).resolve().parents[1]
    ap.add_argument("--readme", help="the README to take the examples from (default: the clone's README.md)")
    ap.add_argument("--timeout", type=float, default=600, help="seconds per block (default 600)")
    ap.add_argument("--keep", action="store_true", help="keep the clone the examples ran in")
    args = ap.parse_args()

    for tool in ("codedcam", "python"):
        if shutil.which(tool) is None:
            print(f"readme examples: `{tool}` is not on PATH (put target/debug and the venv's bin there)",
                  file=sys.stderr)
            return 1
    work = pathlib.Path(tempfile.mkdtemp(prefix="readme-examples-"))
    clone = work / "codedcam"
    # A fresh clone of the committed tree (a local clone: hard links, a second or so).
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(root), str(clone)], check=True)
    found = blocks(pathlib.Path(args.readme or clone / "README.md").read_text())
    if not found:
        print("README.md has no shell or Python examples", file=sys.stderr)
        return 1
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    ran = skipped = 0
    start_all = time.monotonic()
    try:
        for line, lang, code, skip in found:
            name = f"README.md:{line} ({lang})"
            if skip is not None:
                print(f"{name}: skipped ({skip})", flush=True)
                skipped += 1
                continue
            cmd = ["bash", "-euo", "pipefail", "-s"] if lang == "sh" else ["python", "-c", PY_RUNNER]
            t0 = time.monotonic()
            try:
                p = subprocess.run(cmd, input=code, text=True, cwd=clone, env=env, capture_output=True,
                                   timeout=args.timeout)
                rc, output = p.returncode, p.stdout + p.stderr
            except subprocess.TimeoutExpired as e:
                rc = None
                output = (e.stdout or b"").decode(errors="replace") + (e.stderr or b"").decode(errors="replace")
            took = time.monotonic() - t0
            if rc != 0:
                why = f"timed out after {args.timeout:.0f} s" if rc is None else f"exit code {rc}"
                print(f"{name}: FAILED ({why}, {took:.1f} s). The block:\n{code}\nIts output (last 60 lines):",
                      file=sys.stderr)
                print("\n".join(output.splitlines()[-60:]), file=sys.stderr)
                print(f"readme examples: the example at {name} failed", file=sys.stderr)
                return 1
            print(f"{name}: ok ({took:.1f} s)", flush=True)
            ran += 1
    finally:
        if args.keep:
            print(f"the examples ran in {clone}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    print(f"readme examples: {ran} ran, {skipped} skipped (reasons above), "
          f"{time.monotonic() - start_all:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
