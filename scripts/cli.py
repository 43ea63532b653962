"""Command-line dispatch shared by ``seal_bench.py`` and ``seal_experiment.py``.

A program module provides ``add_arguments(parser)`` and ``run(**options) -> dict``;
argparse only maps onto ``run``. With ``--json`` the result is printed as one JSON object
on the last stdout line.

Bad input (a ``ValueError`` from ``run``: a rejected scenario, option or file, or an
``OSError`` on a file the user named) is one line on stderr, ``<program> <name>: error:
<message>`` (the message names the file and field), and exit code 2, like argparse's own
usage errors; ``SEAL_TRACEBACK=1`` shows the traceback instead.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import sys


def dispatch(description: str, programs: dict[str, str], argv=None) -> int:
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="program", required=True)
    modules = {}
    for name, modname in programs.items():
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name != modname:
                raise
            continue  # this program is not part of the tree yet
        modules[name] = mod
        doc = (mod.__doc__ or name).strip().splitlines()[0]
        p = sub.add_parser(name, help=doc, description=mod.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
        mod.add_arguments(p)
    args = vars(parser.parse_args(argv))
    name = args.pop("program")
    as_json = args.pop("json")
    try:
        result = modules[name].run(**args)
    except (ValueError, OSError) as e:
        if os.environ.get("SEAL_TRACEBACK"):
            raise
        msg = " ".join(str(e).split()) or type(e).__name__
        print(f"{parser.prog} {name}: error: {msg}", file=sys.stderr, flush=True)
        return 2
    if as_json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0
