"""Make the README's pictures: the example pair, and a FAUST_r pair matched right and mirrored.

    python benchmarks/pictures.py [--data ../shared/data] [--out docs]

The mirrored map is sfop's map composed with the target's own left/right
symmetry (:func:`sfop.symmetry.symmetry_map`): what a symmetric flip looks like.
"""

import argparse
import os
import sys

import sfop
from sfop import viz
from sfop.geometry import unit_area
from sfop.symmetry import symmetry_map

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs"))
    args = ap.parse_args()
    off = os.path.join(args.data, "FAUST_r", "off")
    a, b = (os.path.join(off, f"tr_reg_{i}.off") for i in ("080", "082"))
    A, B = sfop.prepare(a), sfop.prepare(b)
    p2p = sfop.match(A, B).p2p
    mirrored = symmetry_map(B)[p2p]  # the map followed by b's left/right symmetry
    (Va, Fa), (Vb, Fb) = sfop.read_mesh(a), sfop.read_mesh(b)
    Na, Nb = unit_area(Va, Fa)[0], unit_area(Vb, Fb)[0]
    cb = viz.position_colors(Nb)
    panels = [
        ("target", Nb, Fb, cb),
        ("source, sfop's map", Na, Fa, viz.transfer_colors(p2p, cb)),
        ("source, mirrored map", Na, Fa, viz.transfer_colors(mirrored, cb)),
    ]
    out = os.path.join(args.out, "faust_pair.png")
    viz.render_panels(panels, out)
    print(out)


if __name__ == "__main__":
    main()
