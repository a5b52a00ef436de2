"""The rose diagrams of a run (Figs 7-9): for each requested strain the nearest frame, both fits of its
contacts (Eqs 3-8, :mod:`simshear.analysis.fabric`) and the summary's entry for it (``at_strains``),
with a warning where the fit is unreliable (:data:`MIN_FIT_CONTACTS`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simshear.analysis.options import ESTIMATORS
from simshear.analysis.runs import safe_frame_fabric, select_frames
from simshear.analysis.series import SeriesTable

__all__ = ["MIN_FIT_CONTACTS", "rose_diagrams"]

#: a Fourier fit of the contact normals from M contacts has a standard error of about sqrt(2 / M) in
#: a (each normal contributes cos 2 theta, variance 1/2, and a = 2 <cos 2(theta - theta_a)>): below
#: 50 contacts that is 0.2 or more, the size of the anisotropy itself, and the fit is flagged; a > 1
#: is no distribution at all (E(theta) = (1 + a cos 2(theta - theta_a)) / 2 pi turns negative)
MIN_FIT_CONTACTS = 50


def _rose_entry(table: SeriesTable, req: float, k: int, got: float, fab, notes: list[str]) -> dict[str, Any]:
    """The summary's entry for one rose-diagram strain: the frame used, both estimators' anisotropies
    there, theta_sigma and q/p at the nearest record, and a warning for an unreliable fit."""
    entry: dict[str, Any] = {"requested_strain": req, "frame": k, "shear_strain": got}
    if abs(got - req) > 2e-3:
        entry["note"] = f"no frame at gamma = {req:g}; the nearest is at {got:.4g}"
        notes.append(f"--strains {req:g}: no frame there, using the nearest at gamma = {got:.4g}")
    if fab is None:
        entry["note"] = "no contacts in the frame"
        return entry
    entry["n_contacts"] = fab.n_contacts
    a_fit = fab.estimator("binned").a
    if fab.n_contacts < MIN_FIT_CONTACTS or not a_fit <= 1.0:
        entry["warning"] = (
            f"unreliable fit: {fab.n_contacts} contacts (at least {MIN_FIT_CONTACTS} wanted), a = {a_fit:.3g}"
            + (" > 1 is no distribution" if a_fit > 1.0 else "")
        )
        notes.append(f"gamma = {got:.4g}: {entry['warning']}")
    for est in ESTIMATORS:
        an = fab.estimator(est)
        entry[est] = {
            "a": an.a, "theta_a_deg": an.theta_a_deg, "a_n": an.a_n, "theta_n_deg": an.theta_n_deg,
            "a_t": an.a_t, "theta_t_deg": an.theta_t_deg, "f0": an.f0, "residual_E": an.residual_E,
            "residual_fn": an.residual_fn, "residual_ft": an.residual_ft,
        }  # fmt: skip
    if table.n_rows:
        i = int(np.argmin(np.abs(table["shear_strain"] - got)))
        entry["theta_sigma_deg"] = float(np.degrees(table["theta_sigma"][i]))
        entry["stress_ratio"] = float(table["stress_ratio"][i])
    return entry


def rose_diagrams(run, table: SeriesTable, frames, strains, bins: float, region: str, notes: list[str]):
    """The rose diagrams at the requested ``strains`` (-), each at the nearest frame: ([summary entry
    per requested strain], [(requested, frame, strain, FabricResult)] per distinct frame with contacts).
    ``frames``: a :func:`simshear.analysis.runs.fabric_frames` list or None (each frame's fabric is then computed here, with
    ``bins`` [deg] and ``region``); ``notes`` collects what the reader should know (a frame far from
    the strain asked, an unreliable fit)."""
    roses, rose_fabrics, used = [], [], set()
    for req, k, got in select_frames(run.frame_strains(), strains):
        fab = frames[k][2] if frames is not None else safe_frame_fabric(run, k, bins, region)
        roses.append(_rose_entry(table, req, k, got, fab, notes))
        if fab is not None and k not in used:
            rose_fabrics.append((req, k, got, fab))
            used.add(k)
    return roses, rose_fabrics
