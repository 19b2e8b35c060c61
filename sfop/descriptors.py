"""Step 2: the wave kernel signature (Aubry, Schlichting & Cremers 2011)."""

import numpy as np

from .errors import InputError


def wks_energies(evals, n_energies=100, variance=7.0):
    """Log-energies and the bandwidth sigma for the WKS of a spectrum.

    The energies are spread evenly over [log lambda_2, log lambda_k], trimmed by
    2 sigma at both ends, with sigma = variance * (range / n_energies). Zero
    eigenvalues are detected relative to the largest one, so a scaled mesh gives
    the same energies shifted by a constant.

    Returns ``(energies (E,), sigma, nonzero (k,) bool)``.
    """
    evals = np.asarray(evals, dtype=np.float64)
    nonzero = evals > 1e-8 * evals.max()
    if nonzero.sum() < 2:
        raise InputError("WKS needs at least two non-zero eigenvalues")
    logs = np.log(evals[nonzero])
    e_min, e_max = logs.min(), logs.max()
    sigma = variance * (e_max - e_min) / n_energies
    e_min, e_max = e_min + 2 * sigma, e_max - 2 * sigma
    return np.linspace(e_min, e_max, n_energies), sigma, nonzero


def wks(evals, evecs, mass=None, n_energies=100, variance=7.0):
    """Wave kernel signature of every vertex.

    Parameters
    ----------
    evals : (k,) eigenvalues. evecs : (n, k) A-orthonormal eigenvectors.
    mass : (n,) lumped mass; if given each descriptor is scaled to unit A-norm.
    n_energies : number of log-energies E.

    Returns
    -------
    (n, E) float64 array.
    """
    energies, sigma, nz = wks_energies(evals, n_energies, variance)
    logs = np.log(evals[nz])
    coefs = np.exp(-((energies[:, None] - logs[None, :]) ** 2) / (2 * sigma**2))  # (E, k')
    coefs /= coefs.sum(axis=1, keepdims=True)
    D = (evecs[:, nz] ** 2) @ coefs.T
    if mass is not None:
        D /= np.sqrt(mass @ D**2)[None, :]
    return D
