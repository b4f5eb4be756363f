"""Neck-resolution variants of the rider MJCF (for studies; the package uses ``rider.xml``).

``python models/build_variants.py --out DIR [--variants base2,c1yaw,...]`` writes, per variant of
``build_rider.CHAINS``, ``<name>.xml`` and ``<name>_meta.json``: the rider of ``build_rider.py``
with that chain of lumped neck bodies between the torso and the skull (hinges at the
ratio-weighted centre of the HYOID levels each stands for, dofs named ``<body>_<axis>``, via
points on every body a straight muscle segment skips). ``base2`` is the model before issue 9
(C7..C1 | skull), ``c1yaw`` the adopted one (``rider.xml``), ``v4_c1yaw`` the 9-dof candidate.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from build_rider import CHAINS, write


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--variants", default=",".join(CHAINS))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.variants.split(","):
        meta = write(args.out, name, 0.0, chain_name=name)
        dropped = [x["name"] for x in meta["excluded_muscles"]]
        print(
            f"{name}: {len(meta['neck_dofs'])} neck dofs, {len(meta['muscles'])} muscles, "
            f"dropped {dropped}"
        )


if __name__ == "__main__":
    main()
