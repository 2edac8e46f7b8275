"""How many programs of a folder of real G-code the machine plans, refuses with a message, or fails on.

Every ``*.ngc``, ``*.nc``, ``*.gcode``, ``*.tap`` file under the folder is read and planned with the
machine's default set-up (:func:`dobguard.machine.programs.plan_program`), and counted as

- planned: the NC's path table was made;
- refused: a :class:`dobguard.machine.gcode.ProgramError` naming the line and the cause (the top causes
  are listed, the line numbers and the quoted source taken off);
- a traceback: any other exception (each is listed with its file: a defect).

``--wide`` plans with every axis's travel widened to +-10 m: what the dialect accepts, whatever the
program's size (LinuxCNC's examples are written for many machines; on this one most travel beyond its
table).

Usage: ``python benchmarks/gcode_corpus.py FOLDER [--wide] [--top 15]`` (LinuxCNC's examples: its
``nc_files`` folder, e.g. from a clone of github.com/LinuxCNC/linuxcnc).  Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
import time
import traceback
from dataclasses import replace
from pathlib import Path

from dobguard.machine.gcode import ProgramError
from dobguard.machine.programs import plan_program
from dobguard.machine.setup import Setup

SUFFIXES = (".ngc", ".nc", ".gcode", ".tap")


def cause(message: str) -> str:
    """A refusal's cause: the message without its ``file:line:`` and the quoted line."""
    text = re.sub(r"^[^:]*:\d+: ", "", message)
    text = re.sub(r"^[^:]*: ", "", text) if text == message else text
    text = re.sub(r": '.*'$", "", text)
    # numbers and words vary per program: keep the kind of refusal
    text = re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "N", text)
    return re.sub(r"'[^']*'", "'...'", text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--wide", action="store_true", help="every axis's travel +-10 m (no soft limits)")
    parser.add_argument("--top", type=int, default=15, help="how many causes of refusal to list")
    args = parser.parse_args(argv)
    files = sorted(p for p in args.folder.rglob("*") if p.is_file() and p.suffix.lower() in SUFFIXES)
    if not files:
        print(f"no G-code files ({', '.join(SUFFIXES)}) under {args.folder}", file=sys.stderr)
        return 2
    setup = Setup()
    if args.wide:
        setup = replace(setup, travel=((-10.0, 10.0),) * 3)
    planned, refused, crashed = [], collections.Counter(), []
    start = time.perf_counter()
    for path in files:
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
            plan_program(text, setup=setup, name=path.name)
        except ProgramError as exc:
            refused[cause(str(exc))] += 1
        except Exception:  # noqa: BLE001 - counted and listed: a defect
            crashed.append((path, traceback.format_exc(limit=3)))
        else:
            planned.append(path)
    seconds = time.perf_counter() - start
    n_refused = sum(refused.values())
    print(f"{len(files)} programs under {args.folder} ({'travel +-10 m' if args.wide else 'the set-up travel'}),"
          f" {seconds:.1f} s:")
    print(f"  planned: {len(planned)}")
    print(f"  refused with a message: {n_refused}")
    print(f"  tracebacks: {len(crashed)}")
    print(f"the top causes of refusal ({min(args.top, len(refused))} of {len(refused)}):")
    for text, count in refused.most_common(args.top):
        print(f"  {count:4d}  {text}")
    for path, tb in crashed:
        print(f"traceback: {path}\n{tb}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
