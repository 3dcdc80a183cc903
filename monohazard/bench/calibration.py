"""Calibration of cue evidence: reliability diagrams, expected calibration error, weight fits.

A configuration's final map gives every evaluated ground-truth cell (observed, not obstacle
or outside; :func:`monohazard.bench.run.calibration_cells`) a log-odds L per class; its
predicted hazard probability is p = 1 / (1 + exp(-L)). Cells the configuration never touched
(L = 0, the prior) are left out of the diagram and counted as ``coverage``.

Expected calibration error over B equal-width bins of p with n_b cells each::

    ECE = sum_b (n_b / N) |freq_b - mean_p_b|

:func:`fit_weights` fits, per class, non-negative weights w (one per cue) so that
sigmoid(sum_c w_c L_c) best predicts the labels (logistic log-loss, no intercept: no
evidence stays unknown), from the single-cue runs on the ``train`` split. The grid clamps
log-odds while it accumulates, so a weight applied per reading and the same weight applied
to the final map differ where the clamp was reached; the weights are a first-order fit.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from monohazard.bench.run import ConfigResult

N_BINS = 10
CLASSES = ("dropoff", "overhang")


def reliability(L: NDArray[np.floating[Any]], y: NDArray[np.bool_], n_bins: int = N_BINS) -> dict[str, Any]:
    """Reliability bins and ECE of log-odds ``L`` (N,) against labels ``y`` (N,)."""
    L = np.asarray(L, np.float64)
    y = np.asarray(y, bool)
    touched = np.abs(L) > 1e-6
    p = 1.0 / (1.0 + np.exp(-L[touched]))
    yt = y[touched]
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    b = np.clip(np.digitize(p, edges[1:-1]), 0, n_bins - 1)
    bins = []
    ece = 0.0
    for k in range(n_bins):
        m = b == k
        n = int(m.sum())
        mean_p = float(p[m].mean()) if n else None
        freq = float(yt[m].mean()) if n else None
        if n and mean_p is not None and freq is not None:
            ece += n / max(len(p), 1) * abs(freq - mean_p)
        bins.append({"lo": float(edges[k]), "hi": float(edges[k + 1]), "cells": n, "mean_p": mean_p, "freq": freq})
    return {
        "cells": len(L),
        "touched": int(touched.sum()),
        "coverage": float(touched.mean()) if len(L) else None,
        "positives": int(y.sum()),
        "ece": float(ece) if len(p) else None,
        "bins": bins,
    }


def config_reliability(r: ConfigResult) -> dict[str, Any]:
    out = {}
    for cls in CLASSES:
        per = r.cells.get(cls, [])
        if not per:
            continue
        L = np.concatenate([c[2] for c in per])
        y = np.concatenate([c[3] for c in per])
        out[cls] = reliability(L, y)
    return out


def plot_reliability(name: str, rel: dict[str, Any], path: Path) -> None:
    """Reliability diagram (PNG): observed frequency vs predicted probability per class."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(CLASSES), figsize=(8, 4), squeeze=False)
    for ax, cls in zip(axes[0], CLASSES, strict=True):
        ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--")
        d = rel.get(cls)
        if d:
            pts = [(b["mean_p"], b["freq"], b["cells"]) for b in d["bins"] if b["cells"]]
            if pts:
                xs, ys, _ = zip(*pts, strict=True)
                ax.plot(xs, ys, "o-", color="C0")
                ax2 = ax.twinx()
                ax2.bar(
                    [0.5 * (b["lo"] + b["hi"]) for b in d["bins"]],
                    [b["cells"] for b in d["bins"]],
                    width=0.09,
                    alpha=0.2,
                    color="C1",
                )
                ax2.set_yscale("log")
                ax2.set_ylabel("cells")
            ece = d["ece"]
            ax.set_title(f"{cls}: ECE {ece:.3f}" if ece is not None else f"{cls}: no evidence")
        else:
            ax.set_title(f"{cls}: no cells")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("predicted hazard probability")
        ax.set_ylabel("observed frequency")
    fig.suptitle(name)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_calibration(results: list[ConfigResult], out: Path, suite: str) -> dict[str, Any]:
    """``calibration.json`` and one ``calibration/<config>.png`` per configuration."""
    d = out / "calibration"
    d.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"suite": suite, "bins": N_BINS, "configs": {}}
    for r in results:
        if not r.cells:
            continue
        rel = config_reliability(r)
        doc["configs"][r.name] = rel
        plot_reliability(f"{r.name} ({suite})", rel, d / f"{r.name}.png")
    (out / "calibration.json").write_text(json.dumps(doc, indent=1))
    return doc


def format_ece(doc: dict[str, Any]) -> str:
    lines = ["| configuration | drop ECE | drop coverage | over ECE | over coverage |", "|---|---|---|---|---|"]
    for name, rel in doc["configs"].items():
        cols = []
        for cls in CLASSES:
            c = rel.get(cls) or {}
            e, cov = c.get("ece"), c.get("coverage")
            cols += ["-" if e is None else f"{e:.3f}", "-" if cov is None else f"{100 * cov:.0f}%"]
        lines.append(f"| {name} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def _features(per_cue: dict[str, ConfigResult], cls: str) -> tuple[NDArray[np.float64], NDArray[np.bool_], list[str]]:
    """Cells x cues matrix of final log-odds on cells every run evaluated, and labels."""
    cues = sorted(per_cue)
    scenes = None
    for r in per_cue.values():
        names = {c[0] for c in r.cells.get(cls, [])}
        scenes = names if scenes is None else scenes & names
    X_parts, y_parts = [], []
    for scene in sorted(scenes or ()):
        cols: list[NDArray[np.float64]] = []
        ref_idx: NDArray[np.int64] | None = None
        labels: NDArray[np.bool_] | None = None
        for cue in cues:
            _, idx, L, y = next(c for c in per_cue[cue].cells[cls] if c[0] == scene)
            if ref_idx is None:
                ref_idx, labels = idx, y
            if not np.array_equal(idx, ref_idx):  # same poses -> same evaluated cells; be safe
                common = np.intersect1d(ref_idx, idx)
                raise ValueError(f"{scene}: runs evaluated different cells ({len(common)} in common)")
            cols.append(np.asarray(L, np.float64))
        X_parts.append(np.column_stack(cols))
        assert labels is not None
        y_parts.append(labels)
    if not X_parts:
        return np.zeros((0, len(cues))), np.zeros(0, bool), cues
    return np.vstack(X_parts), np.concatenate(y_parts), cues


def fit_weights(per_cue: dict[str, ConfigResult], max_weight: float = 3.0) -> dict[str, dict[str, float]]:
    """Per cue and class the non-negative weight of its log-odds (logistic fit, no intercept)."""
    from scipy.optimize import minimize

    out: dict[str, dict[str, float]] = {c: {} for c in per_cue}
    for cls in CLASSES:
        X, y, cues = _features(per_cue, cls)
        keep = np.any(np.abs(X) > 1e-6, axis=1)
        X, y = X[keep], y[keep]
        if len(y) == 0 or y.all() or not y.any():  # nothing to fit: weights stay as configured
            continue
        s = np.where(y, 1.0, -1.0)

        def loss(
            w: NDArray[np.float64], X: NDArray[np.float64] = X, s: NDArray[np.float64] = s
        ) -> tuple[float, NDArray[np.float64]]:
            z = s * (X @ w)
            # log(1 + exp(-z)) and its gradient, numerically stable
            val = np.logaddexp(0.0, -z)
            g = -(s * (1.0 / (1.0 + np.exp(z))))[:, None] * X
            return float(val.mean()), np.asarray(g.mean(axis=0), np.float64)

        res = minimize(
            loss, np.full(len(cues), 0.5), jac=True, method="L-BFGS-B", bounds=[(0.0, max_weight)] * len(cues)
        )
        for j, (c, w) in enumerate(zip(cues, res.x, strict=True)):
            if np.any(np.abs(X[:, j]) > 1e-6):  # a cue without evidence keeps its weight
                out[c][cls] = round(float(w), 4)
    return out


def calibrated_config(base: Path, weights: dict[str, dict[str, float]], header: str) -> str:
    """YAML text of ``base`` (a bench config) with each cue's fitted per-class weights."""
    import yaml

    doc = yaml.safe_load(base.read_text())
    for entry in doc.get("cues", []):
        w = weights.get(str(entry.get("id", entry.get("cue", entry.get("name")))))
        if w:
            old = entry.get("weight")
            new = dict(old) if isinstance(old, dict) else ({} if old is None else {"dropoff": old, "overhang": old})
            new.update(w)
            entry["weight"] = new
    return header + yaml.safe_dump(doc, sort_keys=False)
