#!/usr/bin/env python3
"""Checks that docs/CLI.md and `numacomp <subcommand> --help` name the same long options.

Usage: check_cli_help.py NUMACOMP_EXE CLI_MD [SUBCOMMAND ...]
       (default subcommands: composite render bench topo)

For each subcommand, the options of its --help (the `--name` that starts an option line) are
compared with the options that the section "## `numacomp <subcommand>`" of CLI_MD mentions:
  - in prose, every `--name`, except inside a backquoted command of another subcommand
    (`numacomp composite --locality` in the topo section belongs to composite);
  - in code blocks, only the options of a command line of this subcommand (the text after
    `numacomp <subcommand>` and its continuation lines, which end in a backslash or are indented);
    mpirun's own options and other subcommands' commands are not counted.
Fails, listing them, on options --help has and the section does not mention, and on options the
section mentions that --help does not have.
"""
import os
import re
import subprocess
import sys

OPTION = re.compile(r"(?<![\w-])--[a-z0-9][a-z0-9-]*")
SUBS = ("composite", "render", "bench", "topo")


def help_options(exe, sub):
    proc = subprocess.run([exe, sub, "--help"], capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        sys.exit(f"`numacomp {sub} --help` exited with {proc.returncode}:\n{proc.stdout}{proc.stderr}")
    found = set()
    for line in proc.stdout.splitlines():
        # CLI11 option lines: "  -i,--input TEXT ...", "  --json  Print ...".
        m = re.match(r"\s+((?:-\w,)*)(--[a-z0-9][a-z0-9-]*)", line)
        if m:
            found.add(m.group(2))
    found.discard("--help")
    if not found:
        sys.exit(f"`numacomp {sub} --help` lists no options:\n{proc.stdout}")
    return found


def section(text, sub):
    lines = text.splitlines()
    head = f"## `numacomp {sub}`"
    try:
        start = next(i for i, l in enumerate(lines) if l.strip() == head)
    except StopIteration:
        sys.exit(f"CLI.md has no section {head}")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return lines[start + 1 : end]


def doc_options(lines, sub):
    found = set()
    in_code = False
    prev = ""
    command = False  # inside a code-block command of this subcommand
    other = re.compile(r"numacomp (?!" + re.escape(sub) + r"\b)(" + "|".join(SUBS) + r")\b")
    mine = re.compile(r"numacomp " + re.escape(sub) + r"\b")
    for line in lines:
        if line.lstrip().startswith("```"):
            in_code, command = not in_code, False
            continue
        if in_code:
            m = mine.search(line)
            if m:
                command = True
                found.update(OPTION.findall(line[m.end():]))
            elif command and (line[:1].isspace() or prev.rstrip().endswith("\\")):
                found.update(OPTION.findall(line))
            else:
                command = False
            prev = line
            continue
        # Prose: drop backquoted commands of other subcommands, then take every option.
        spans = re.sub(r"`[^`]*`", lambda s: "" if other.search(s.group(0)) else s.group(0), line)
        found.update(OPTION.findall(spans))
    return found


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    exe, md = sys.argv[1], sys.argv[2]
    subs = sys.argv[3:] or SUBS
    with open(md, encoding="utf-8") as f:
        text = f.read()
    failed = False
    for sub in subs:
        have = help_options(exe, sub)
        said = doc_options(section(text, sub), sub)
        missing, extra = sorted(have - said), sorted(said - have)
        name = os.path.basename(md)
        if missing:
            failed = True
            print(f"numacomp {sub}: in --help but not in {name}: {' '.join(missing)}")
        if extra:
            failed = True
            print(f"numacomp {sub}: in {name} but not in --help: {' '.join(extra)}")
        if not missing and not extra:
            print(f"numacomp {sub}: {len(have)} options, --help and {name} agree")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
