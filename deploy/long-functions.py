#!/usr/bin/env python3
"""Functions longer than a limit (code lines: blanks and comment-only lines not counted).

  deploy/long-functions.py [--limit 100] [DIR ...]      (default: core io runtime dds)

Uses universal-ctags for where each function starts and ends; a lambda counts inside the
function that holds it. Exit 1 when any is over the limit, so a test can hold the line.
"""
import argparse
import json
import pathlib
import subprocess
import sys


def code_lines(lines):
    count = 0
    in_block = False
    for raw in lines:
        line = raw.strip()
        if in_block:
            if "*/" in line:
                in_block = False
                line = line.split("*/", 1)[1].strip()
            else:
                continue
        if not line or line.startswith("//"):
            continue
        if line.startswith("/*"):
            if "*/" not in line:
                in_block = True
            continue
        count += 1
    return count


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=100)
    parser.add_argument("dirs", nargs="*", default=["core", "io", "runtime", "dds"])
    args = parser.parse_args()
    files = sorted(str(p) for d in args.dirs for p in pathlib.Path(d).rglob("*") if p.suffix in (".cpp", ".hpp"))
    if not files:
        print("long-functions: no sources under " + " ".join(args.dirs), file=sys.stderr)
        return 2
    out = subprocess.run(["ctags", "--output-format=json", "--fields=+ne", "--kinds-c++=f", "--language-force=c++",
                          "-o", "-"] + files, check=True, capture_output=True, text=True).stdout
    over = []
    for row in out.splitlines():
        tag = json.loads(row)
        if tag.get("name", "").startswith("__anon") or "end" not in tag:
            continue
        text = pathlib.Path(tag["path"]).read_text().splitlines()
        n = code_lines(text[tag["line"] - 1:tag["end"]])
        if n > args.limit:
            over.append((n, tag["path"], tag["line"], tag.get("scope", "") + "::" + tag["name"]))
    for n, path, line, name in sorted(over, reverse=True):
        print(f"{n:4d}  {path}:{line}  {name.lstrip(':')}")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
