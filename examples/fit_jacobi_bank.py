"""Fit Jacobi-polynomial filters to a target bank and write a schedule JSON.

The shipped ``jacobi`` preset was made by this script: a least-squares fit, in
the orthonormal Chebyshev basis (a = b = -1/2) of order 8, of the 6-filter Meyer
bank on x = 2 lambda / lambda_max - 1 in [-1, 1].

Run: python examples/fit_jacobi_bank.py OUT.json [--order 8 --filters 6 --a -0.5 --b -0.5]
"""

import argparse
import json

import numpy as np

from sfop.filters import jacobi_basis, meyer


def fit(order, n_filters, a, b, samples=2000):
    x = np.linspace(-1, 1, samples)
    lam = (x + 1) / 2  # lambda / lambda_max
    target = meyer(lam, n_filters, 1.0)  # (S, samples)
    basis = jacobi_basis(x, a, b, order)  # (L+1, samples)
    w, *_ = np.linalg.lstsq(basis.T, target.T, rcond=None)
    return w.T  # (S, L+1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--order", type=int, default=8)
    ap.add_argument("--filters", type=int, default=6)
    ap.add_argument("--a", type=float, default=-0.5)
    ap.add_argument("--b", type=float, default=-0.5)
    ap.add_argument("--k", type=int, default=128)
    ap.add_argument("--iterations", type=int, default=5)
    args = ap.parse_args()
    w = fit(args.order, args.filters, args.a, args.b)
    schedule = {
        "name": "jacobi",
        "description": f"Jacobi (a={args.a:g}, b={args.b:g}) order {args.order}: "
        f"{args.filters} polynomial filters fitted to a Meyer bank, k={args.k}",
        "stages": [
            {
                "family": "jacobi",
                "a": args.a,
                "b": args.b,
                "order": args.order,
                "filters": args.filters,
                "coefficients": np.round(w, 8).tolist(),
                "sizes": args.k,
                "iterations": args.iterations,
            }
        ],
    }
    text = json.dumps(schedule, indent=2)
    # one line per coefficient row
    rows = ",\n        ".join(json.dumps(r) for r in schedule["stages"][0]["coefficients"])
    start = text.index('"coefficients": [') + len('"coefficients": [')
    end = text.index("]\n      ],", start) + len("]\n      ]")
    text = text[:start] + "\n        " + rows + "\n      ]" + text[end:]
    json.loads(text)  # still valid
    with open(args.out, "w") as fh:
        fh.write(text + "\n")


if __name__ == "__main__":
    main()
