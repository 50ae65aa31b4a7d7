#!/usr/bin/env python3
"""The minimum Rust version, checked: the workspace's `rust-version` (Cargo.toml) must be at least every locked
dependency's own `rust-version` (read by `cargo metadata` from the packages' manifests in ~/.cargo/registry,
for everything a Linux build with all features compiles), and the README must state the same version.

    python3 .ci/msrv.py          # prints the dependencies that need the newest Rust

The workspace's own code can need more than its dependencies (codedcam's OMP kernels use the AVX-512 target
features, stable since Rust 1.89); that part is set by hand in Cargo.toml and cannot be derived here.
"""
import json
import re
import subprocess
import sys
from pathlib import Path

root = Path(__file__).resolve().parents[1]
meta = json.loads(subprocess.run(
    ["cargo", "metadata", "--format-version", "1", "--locked", "--all-features",
     "--filter-platform", "x86_64-unknown-linux-gnu"],
    cwd=root, check=True, capture_output=True, text=True).stdout)


def version(v):
    return tuple(int(x) for x in v.split("."))


packages = {p["id"]: p for p in meta["packages"]}
nodes = {n["id"]: n for n in meta["resolve"]["nodes"]}
members = set(meta["workspace_members"])
seen, stack = set(), list(members)
while stack:
    i = stack.pop()
    if i not in seen:
        seen.add(i)
        stack.extend(d["pkg"] for d in nodes[i]["deps"])
deps = sorted(((packages[i].get("rust_version") or "0", packages[i]["name"], packages[i]["version"])
               for i in seen - members), key=lambda r: version(r[0]), reverse=True)
declared = {packages[i]["rust_version"] for i in members}
if len(declared) != 1:
    sys.exit(f"the workspace members declare different rust-versions: {sorted(declared)}")
declared = declared.pop()
newest = deps[0][0]
print(f"rust-version {declared} (Cargo.toml); the locked dependencies need at most {newest}: "
      + ", ".join(f"{n} {v} ({r})" for r, n, v in deps[:4]))
if version(newest) > version(declared):
    sys.exit(f"a locked dependency needs Rust {newest}, newer than the declared rust-version {declared}")
stated = re.findall(r"Rust toolchain \(\**(\d+\.\d+) or newer", (root / "README.md").read_text())
if stated != [declared]:
    sys.exit(f"README.md states Rust {stated}, Cargo.toml's rust-version is {declared}")
