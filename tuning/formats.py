"""``mjx-rider formats [KIND]``: the input file formats, printed from the readers' own
documentation (one source of truth: the docstrings of the modules that read each file)."""

from __future__ import annotations

import argparse
import re
import sys

KINDS = ("csv", "trial", "params", "spec")


def _section(doc: str, start: str, stop: str | None = None) -> str:
    i = doc.index(start)
    j = doc.index(stop, i + len(start)) if stop else len(doc)
    return doc[i:j].rstrip() + "\n"


def _params_doc(params) -> str:
    import json

    example = json.dumps(params.to_dict(params.default_params()), indent=1)
    return (params.__doc__.strip() + "\n\nA JSON object with any subset of these keys (the "
            "rest from default_params(); a tune/fit result.json works too, its \"params\" key "
            "is read). The defaults:\n\n" + example + "\n")


def text(kind: str | None = None) -> str:
    """The documentation of ``kind`` (``KINDS``), or of all of them."""
    from mjx_rider import csvio, jsonio, motion_formats
    from mjx_rider import params as rp
    from tuning import spec as sp
    from tuning import trials

    parts = {
        "csv": "# Scenario input files (mjx-rider simulate --scenario FILE.csv, tune)\n\n"
               + _section(csvio.__doc__, "## General layout", "## Writing") + "\n"
               + _section(motion_formats.__doc__, "## Prescribed-motion formats") + "\n"
               + _section(jsonio.__doc__, "## JSON files"),
        "trial": "# Trial files (mjx-rider fit --trials)\n\n"
                 + _section(trials.__doc__, "## Trial file format", "`write_trial`"),
        "params": "# Parameter files (--params, --base, --init)\n\n" + _params_doc(rp),
        "spec": "# Spec files (--spec FILE.json): which parameters are free\n\n"
                + re.sub(r"\n\s*\n", "\n\n", sp.__doc__.strip()) + "\n\nJSON: "
                "{\"free\": [{\"name\": \"flexor.kp\", \"lo\": 0.5, \"hi\": 50, \"log\": true}, "
                "{\"name\": \"delay\", \"lo\": 0, \"hi\": 0.12}], \"base\": {...params...}} "
                "(\"init\" and \"spread\" optional per entry; \"base\" and \"description\", "
                "a text for the reader, optional).\n",
    }
    if kind is None:
        return "\n".join(parts[k] for k in KINDS)
    return parts[kind]


def cmd_formats(a: argparse.Namespace) -> int:
    sys.stdout.write(text(a.kind))
    return 0


def add_subcommand(sub) -> None:
    from mjx_rider.cli import HelpFormatter

    f = sub.add_parser("formats", help="print the input file formats (CSV, trial, params, spec)",
                       description="Print the formats of the files mjx-rider reads.",
                       formatter_class=HelpFormatter)
    f.add_argument("kind", nargs="?", choices=KINDS, default=None,
                   help="one format (default: all)")
    f.set_defaults(func=cmd_formats)
