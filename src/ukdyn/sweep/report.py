"""The summary of a sweep from its stored rows: ``summary.json`` and figures (PNG + SVG).

It reads only the output directory (:func:`ukdyn.sweep.storage.read_results`),
so ``ukdyn sweep --report DIR`` redoes it at any time, also for a sweep that
is still running or was interrupted (then over the chunks present).

Figures (``DIR/figures``):

* ``distribution.{png,svg}``: histogram of every metric per trajectory/controller;
* ``worst_cases.{png,svg}``: the worst rollouts of the primary metric, labelled
  by rollout number and perturbation;
* ``metric_vs_<perturbation>.{png,svg}``: the primary metric against each
  perturbed parameter or initial offset (tracking studies).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

from .storage import _atomic_bytes, read_results

__all__ = ["summarize", "write_report"]

_ID_COLUMNS = ("rollout", "trajectory", "grid", "run", "case", "controller", "status", "status_name", "fail_time", "message")
_WORST = 10
_SCATTER = 20000
_UNITS = {
    "x_rms": "m",
    "y_rms": "m",
    "pos_rms": "m",
    "final_error": "m",
    "final_heading_error": "rad",
    "max_heading_error": "rad",
    "peak_torque": "N m",
    "saturated_fraction": "",
    "failed": "",
}


def _label(k: str) -> str:
    u = _UNITS.get(k, "")
    return f"{k} ({u})" if u else k


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


class _Text:
    """A text column as category codes (int32) and labels: a few bytes per row, no Python strings."""

    def __init__(self, column) -> None:
        enc = column.dictionary_encode().combine_chunks()
        self.codes = enc.indices.to_numpy(zero_copy_only=False).astype(np.int64)
        self.labels = [str(x) for x in enc.dictionary.to_pylist()]

    def __getitem__(self, i: int) -> str:
        return self.labels[int(self.codes[i])]

    def __len__(self) -> int:
        return self.codes.size

    def counts(self, mask: np.ndarray | None = None) -> dict[str, int]:
        """Rows per label (where ``mask``), sorted by label."""
        c = self.codes if mask is None else self.codes[mask]
        n = np.bincount(c, minlength=len(self.labels))
        return {self.labels[i]: int(n[i]) for i in sorted(range(len(self.labels)), key=lambda i: self.labels[i]) if n[i]}


def _columns(table) -> dict:
    """Numeric columns as NumPy arrays, text columns as :class:`_Text` (memory ~8 bytes per row and column)."""
    import pyarrow as pa

    out: dict = {}
    for name in table.column_names:
        if name == "message":  # free text of failed Python rollouts: not summarized
            continue
        col = table.column(name)
        if pa.types.is_list(col.type):  # histories (error vs time, paths): not summarized
            continue
        out[name] = _Text(col) if pa.types.is_string(col.type) else col.to_numpy()
    return out


def _metric_names(cols: dict) -> list[str]:
    return [
        k
        for k in cols
        if k not in _ID_COLUMNS
        and not k.startswith(("parameters.", "q0.", "qd0."))
        and not isinstance(cols[k], _Text)
        and np.issubdtype(cols[k].dtype, np.number)
    ]


def _perturbation_names(cols: dict) -> list[str]:
    return [k for k in cols if k.startswith(("parameters.", "q0.", "qd0."))]


def primary_metric(metrics: list[str]) -> str | None:
    """The metric ranked in worst cases and plotted against the parameters."""
    for m in ("pos_rms", "y_rms", "final_error"):
        if m in metrics:
            return m
    return metrics[0] if metrics else None


def _groups(cols: dict) -> list[tuple[str, np.ndarray]]:
    """(``trajectory/controller``, row mask) in order of first appearance."""
    tr, ct = cols["trajectory"], cols["controller"]
    key = tr.codes * len(ct.labels) + ct.codes
    uniq, first = np.unique(key, return_index=True)
    out = []
    for u in uniq[np.argsort(first)]:
        a, b = divmod(int(u), len(ct.labels))
        out.append((f"{tr.labels[a]}/{ct.labels[b]}", key == u))
    return out


def _worst(cols: dict, prim: str, perts: list[str], monte: np.ndarray, mask: np.ndarray, k: int) -> list[dict]:
    """The k worst Monte-Carlo rows of ``mask`` by ``prim`` (failed/diverged first), in rollout order on ties."""
    st = cols["status_name"]
    v = np.asarray(cols[prim], float)
    bad = np.where(np.isfinite(v), v, np.inf)
    bad = np.where(monte & mask, bad, -np.inf)
    out = []
    for i in np.argsort(-bad, kind="stable")[:k]:
        if not (monte[i] and mask[i]):
            continue
        row = {
            "rollout": int(cols["rollout"][i]),
            "trajectory": cols["trajectory"][i],
            "controller": cols["controller"][i],
            "status": st[i],
            prim: float(v[i]),
        }
        for p in perts:
            row[p] = float(cols[p][i])
        if "case" in cols:
            row["case"] = int(cols["case"][i])
        out.append(row)
    return out


def summarize(cols: dict, manifest: dict) -> dict:
    """The content of ``summary.json``."""
    metrics = _metric_names(cols)
    perts = _perturbation_names(cols)
    prim = primary_metric(metrics)
    st = cols["status_name"]
    n = len(st)
    monte = np.asarray(cols["case"]) >= 0 if "case" in cols else np.ones(n, bool)
    groups = {}
    for key, m in _groups(cols):
        g: dict = {"rollouts": int(m.sum()), "status": st.counts(m)}
        if "case" in cols and np.any(m & ~monte):
            ideal = np.flatnonzero(m & ~monte)[0]
            g["ideal"] = {k: float(cols[k][ideal]) for k in metrics}
        mm = m & monte
        for k in metrics:
            v = np.asarray(cols[k][mm], float)
            fin = v[np.isfinite(v)]
            g[k] = (
                {
                    "finite": int(fin.size),
                    "median": float(np.median(fin)),
                    "mean": float(np.mean(fin)),
                    "p95": float(np.percentile(fin, 95)),
                    "worst": float(np.max(fin)),
                    "best": float(np.min(fin)),
                }
                if fin.size
                else {"finite": 0}
            )
        groups[key] = g
    worst = _worst(cols, prim, perts, monte, np.ones(n, bool), _WORST) if prim is not None else []
    if prim is not None:
        for key, m in _groups(cols):
            groups[key]["worst_cases"] = _worst(cols, prim, perts, monte, m, 3)
    return _json_safe(
        {
            "study": manifest.get("study"),
            "kind": manifest.get("kind"),
            "fingerprint": manifest.get("fingerprint"),
            "rollouts": n,
            "expected_rollouts": manifest.get("n_rows"),
            "complete": bool(manifest.get("complete")),
            "status": st.counts(),
            "primary_metric": prim,
            "metrics": metrics,
            "perturbations": perts,
            "groups": groups,
            "worst_cases": worst,
            "engine": manifest.get("engine", []),
            "run": manifest.get("run", {}),
            "perturbation_specs": manifest.get("perturbations", {}),
        }
    )


def _figures(cols: dict, summary: dict, out: Path) -> list[str]:
    import matplotlib.pyplot as plt  # the backend is the caller's (the CLI picks Agg)

    names: list[str] = []
    out.mkdir(parents=True, exist_ok=True)

    def save(fig, stem: str) -> None:
        fig.tight_layout()
        for ext in ("png", "svg"):
            tmp = out / f".{stem}.tmp.{ext}"
            fig.savefig(tmp, dpi=110, format=ext, metadata={"Date": None} if ext == "svg" else None)
            os.replace(tmp, out / f"{stem}.{ext}")
            names.append(f"figures/{stem}.{ext}")
        plt.close(fig)

    metrics = summary["metrics"]
    prim = summary["primary_metric"]
    groups = _groups(cols)
    monte = np.asarray(cols["case"]) >= 0 if "case" in cols else np.ones(len(cols["rollout"]), bool)
    if metrics:
        ncol = min(3, len(metrics))
        nrow = -(-len(metrics) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.4 * nrow), squeeze=False)
        for ax, k in zip(axes.flat, metrics):
            vals_all = np.asarray(cols[k], float)
            fin_all = vals_all[np.isfinite(vals_all) & monte]
            pos = fin_all[fin_all > 0]
            logx = pos.size > 0 and pos.size == fin_all.size and pos.max() / pos.min() > 50
            bins = (
                np.geomspace(pos.min(), pos.max(), 40)
                if logx and pos.max() > pos.min()
                else (np.linspace(fin_all.min(), fin_all.max(), 40) if fin_all.size and np.ptp(fin_all) > 0 else 10)
            )
            xlabel = _label(k)
            shift, scale = 0.0, 1.0
            if fin_all.size and np.ptp(fin_all) == 0:  # a constant metric: say so instead of a histogram
                ax.text(
                    0.5,
                    0.5,
                    f"all {fin_all.size} rollouts:\n{k} = {fin_all[0]:.6g}",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                )
                ax.set(title=k, xticks=[], yticks=[])
                continue
            if fin_all.size and np.ptp(fin_all) <= 1e-3 * np.max(np.abs(fin_all)):
                # a spread at the rounding level: show the deviation from the median, not an offset axis
                shift = float(np.median(fin_all))
                dev = np.max(np.abs(fin_all - shift))
                e = int(np.floor(np.log10(dev))) if dev > 0 else 0
                scale = 10.0**e
                xlabel = f"({k} − {shift:.10g}) / 1e{e}" + (f" ({_UNITS[k]})" if _UNITS.get(k) else "")
                logx = False
                bins = np.linspace((fin_all.min() - shift) / scale, (fin_all.max() - shift) / scale, 40)
            for key, m in groups:
                v = vals_all[m & monte]
                v = v[np.isfinite(v)]
                if v.size:
                    ax.hist((v - shift) / scale, bins=bins, histtype="step", lw=1.4, label=f"{key} (n={v.size})")
            if logx:
                ax.set_xscale("log")
            else:
                ax.ticklabel_format(axis="x", useOffset=False, style="sci", scilimits=(-3, 4))
            nf = int(np.sum(~np.isfinite(vals_all) & monte))
            ax.set(title=k + (f"  ({nf} failed/diverged not shown)" if nf else ""), xlabel=xlabel, ylabel="rollouts")
            ax.title.set_fontsize(9)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.set_visible(False)
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"{summary['study']}: distribution over {int(monte.sum())} rollouts", fontsize=10)
        save(fig, "distribution")
    if prim is not None and summary["worst_cases"]:
        per = [w for g in summary["groups"].values() for w in g.get("worst_cases", [])]
        wc = per if len(summary["groups"]) > 1 else summary["worst_cases"]
        vals = [float(w[prim]) if not isinstance(w[prim], str) else np.inf for w in wc]
        finite_max = max([v for v in vals if np.isfinite(v)], default=1.0)
        fig, ax = plt.subplots(figsize=(8, 0.45 * len(wc) + 1.2))
        labels = []
        for w in wc:
            extra = ", ".join(f"{p.split('.', 1)[1]}={w[p]:.4g}" for p in summary["perturbations"][:3])
            labels.append(
                f"#{w['rollout']} {w['trajectory']}/{w['controller']}"
                + (f" case {w['case']}" if "case" in w else "")
                + (f" ({extra})" if extra else "")
                + ("" if w["status"] == "ok" else f" [{w['status']}]")
            )
        shown = [v if np.isfinite(v) else finite_max * 1.05 for v in vals]
        colors = ["C0" if np.isfinite(v) else "C3" for v in vals]
        ax.barh(range(len(wc))[::-1], shown, color=colors)
        ax.set_yticks(range(len(wc))[::-1], labels, fontsize=7)
        pos = [x for x in shown if x > 0]
        if pos and max(pos) / min(pos) > 100:
            ax.set_xscale("log")
        ax.set(
            xlabel=_label(prim) + "; red: failed/diverged",
            title=(
                f"worst 3 rollouts of each trajectory/controller by {prim}"
                if wc is per
                else f"worst {len(wc)} rollouts by {prim}"
            ),
        )
        save(fig, "worst_cases")
    if prim is not None:
        v = np.asarray(cols[prim], float)
        n_all = v.size
        thin = max(1, n_all // _SCATTER)  # at most ~_SCATTER points per figure (every k-th rollout)
        keep = np.zeros(n_all, bool)
        keep[::thin] = True
        for p in summary["perturbations"]:
            x = np.asarray(cols[p], float)
            fig, ax = plt.subplots(figsize=(6, 4))
            for key, m in groups:
                ok = m & np.isfinite(v) & monte & keep
                ax.plot(x[ok], v[ok], ".", ms=3, alpha=0.6, label=key, rasterized=True)  # SVG: one bitmap,
                # not ~10^4 markers (a few ms instead of ~0.4 s per figure)
                bad = m & ~np.isfinite(v) & monte
                if bad.any():
                    ax.plot(
                        x[bad],
                        np.full(bad.sum(), np.nanmax(v[np.isfinite(v)]) if np.isfinite(v).any() else 1),
                        "x",
                        color="C3",
                        label=f"{key} failed",
                    )
            if np.all(v[np.isfinite(v)] > 0) and np.isfinite(v).any():
                ax.set_yscale("log")
            group, name = p.split(".", 1)
            spec = summary.get("perturbation_specs", {}).get(group, {}).get(name, {})
            unit = {
                "parameters": " (× nominal)" if spec.get("apply", "scale") == "scale" else " (value)",
                "q0": " (offset of the initial coordinate)",
                "qd0": " (offset of the initial velocity)",
            }[group]
            ax.set(
                xlabel=name + unit,
                ylabel=_label(prim),
                title=f"{prim} vs {name}" + (f" (1 in {thin} of {n_all} rollouts)" if thin > 1 else ""),
            )
            ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))  # no overlapping -0.0004-0.0003
            ax.legend(fontsize=7)
            save(fig, f"metric_vs_{p.replace('.', '_')}")
    return names


def write_report(out: str | os.PathLike, *, figures: bool = True) -> dict:
    """Write ``summary.json`` and the figures of the sweep in ``out`` from its stored rows.

    Parameters
    ----------
    out : str or os.PathLike
        The sweep's output directory (as written by :func:`run_sweep`).
    figures : bool
        Also draw the PNG figures.

    Returns
    -------
    dict
        The summary.  A figure that cannot be drawn does not lose the summary:
        the reason is stored under ``figures_error``.
    """
    out = Path(out)
    table, manifest = read_results(out)
    cols = _columns(table)
    summary = summarize(cols, manifest)
    files: list[str] = []
    if figures:
        try:
            files = _figures(cols, summary, out / "figures")
        except Exception as exc:  # noqa: BLE001 - keep the summary, report the figure problem
            summary["figures_error"] = f"{type(exc).__name__}: {exc}"
            warnings.warn(f"sweep figures not written: {summary['figures_error']}", RuntimeWarning, stacklevel=2)
    summary["files"] = files
    _atomic_bytes(out / "summary.json", json.dumps(summary, indent=1).encode())
    return summary
