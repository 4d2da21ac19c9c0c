"""The summary of a sweep from its stored rows: ``summary.json`` and figures (PNG + SVG).

It reads only the output directory (:class:`ukdyn.sweep.storage.ResultReader`:
``results.parquet``, else the chunks present), so ``ukdyn sweep --report DIR``
redoes it at any time, also for a sweep that is still running or was
interrupted (then over the chunks present).

Memory does not grow with the table beyond one number per row and metric: the
rows are read one row group (at most 65,536 rows) and only the summarized
columns at a time (never the histories or messages), and what is kept for
the whole table is

* one float64 per Monte-Carlo row and metric, per trajectory/controller (the
  exact medians and 95th percentiles need every value: 8 bytes per row and
  metric, 32 bytes per row for ``paper-ellipse``; a histogram is drawn from
  them too);
* the worst rows (10, and 3 per trajectory/controller) by the primary metric;
* the points of the metric-vs-perturbation figures: every k-th rollout
  (k = rollouts // 20,000, so at most ~40,000 points), failed/diverged ones
  included (marked with crosses).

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

from .storage import ResultReader, _atomic_bytes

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


_PREFIXES = ("parameters.", "q0.", "qd0.")


def _is_list(t) -> bool:
    import pyarrow as pa

    return bool(pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t))


def _codes(column) -> tuple[np.ndarray, list[str]]:
    """A text column of one batch as category codes and labels."""
    enc = column.dictionary_encode()
    return enc.indices.to_numpy(zero_copy_only=False).astype(np.int64), [str(x) for x in enc.dictionary.to_pylist()]


def primary_metric(metrics: list[str]) -> str | None:
    """The metric ranked in worst cases and plotted against the parameters."""
    for m in ("pos_rms", "y_rms", "final_error"):
        if m in metrics:
            return m
    return metrics[0] if metrics else None


class _TopK:
    """The k worst rows seen so far: largest ``bad`` first, earlier rows first on ties.

    Fed batch by batch in row order, it keeps what a stable descending sort of
    the whole column would put first (the rows kept and those of a new batch are
    merged by a stable sort, the kept ones being the earlier rows).
    """

    def __init__(self, k: int) -> None:
        self.k = k
        self.bad = np.empty(0)
        self.rows: list[dict] = []

    def add(self, bad: np.ndarray, row) -> None:
        """``bad`` of a batch's rows (−inf: not a candidate); ``row(i)`` the summary row of batch row i."""
        cand = np.flatnonzero(bad > -np.inf)
        if not cand.size:
            return
        top = cand[np.argsort(-bad[cand], kind="stable")[: self.k]]
        both = np.concatenate([self.bad, bad[top]])
        rows = self.rows + [row(int(i)) for i in top]
        keep = np.argsort(-both, kind="stable")[: self.k]
        self.bad = both[keep]
        self.rows = [rows[i] for i in keep]


class _Group:
    """What the report keeps of one trajectory/controller."""

    def __init__(self, key: str, metrics: list[str], perts: list[str]) -> None:
        self.key = key
        self.rows = 0
        self.status: dict[str, int] = {}
        self.ideal: dict | None = None
        self.monte = 0  # Monte-Carlo rows (counted before the values are read)
        self.values: dict[str, np.ndarray] = {}  # metric -> its Monte-Carlo rows, in row order
        self.filled = 0
        self.worst = _TopK(3)
        self.pts: list = []  # primary metric at the scatter rows (finite)
        self.pts_x: dict[str, list] = {p: [] for p in perts}
        self.bad_x: dict[str, list] = {p: [] for p in perts}  # perturbations at the failed/diverged scatter rows

    def status_counts(self) -> dict[str, int]:
        return {k: n for k, n in sorted(self.status.items()) if n}


class _Stats:
    """The sweep's rows reduced to what the summary and the figures need (see the module docstring)."""

    def __init__(self, n: int, metrics: list[str], perts: list[str], has_case: bool) -> None:
        self.n = n
        self.metrics, self.perts, self.prim = metrics, perts, primary_metric(metrics)
        self.has_case = has_case
        self.groups: dict[tuple[str, str], _Group] = {}
        self.status: dict[str, int] = {}
        self.monte = 0
        self.worst = _TopK(_WORST)
        self.thin = max(1, n // _SCATTER)  # at most ~_SCATTER scatter points per figure (every k-th rollout)
        self.prim_max = -np.inf  # of the finite values of the primary metric, all rows
        self.prim_positive = True
        self.out: Path | None = None


def _add_batch(s: _Stats, batch, offset: int) -> None:
    """Fold one record batch (rows ``offset`` ... of the table) into ``s``."""
    metrics, perts, prim = s.metrics, s.perts, s.prim
    b = batch.num_rows
    col = {name: batch.column(name) for name in batch.schema.names}
    trc, trl = _codes(col["trajectory"])
    ctc, ctl = _codes(col["controller"])
    stc, stl = _codes(col["status_name"])
    vals = {k: np.asarray(col[k].to_numpy(zero_copy_only=False), float) for k in metrics}
    raw = {p: col[p].to_numpy(zero_copy_only=False) for p in perts}
    xs = {p: np.asarray(raw[p], float) for p in perts} if prim is not None else {}
    rollout = col["rollout"].to_numpy(zero_copy_only=False)
    case = col["case"].to_numpy(zero_copy_only=False) if s.has_case else None
    monte = case >= 0 if case is not None else np.ones(b, bool)
    for i, c in enumerate(np.bincount(stc, minlength=len(stl))):
        s.status[stl[i]] = s.status.get(stl[i], 0) + int(c)
    s.monte += int(monte.sum())
    if prim is not None:
        v = vals[prim]
        fin = np.isfinite(v)
        if fin.any():
            s.prim_max = max(s.prim_max, float(np.max(v[fin])))
            s.prim_positive = s.prim_positive and bool(np.all(v[fin] > 0))
        bad = np.where(fin, v, np.inf)
        keep = (offset + np.arange(b)) % s.thin == 0

        def row(i: int) -> dict:
            r = {
                "rollout": int(rollout[i]),
                "trajectory": trl[trc[i]],
                "controller": ctl[ctc[i]],
                "status": stl[stc[i]],
                prim: float(v[i]),
            }
            for p in perts:
                r[p] = float(raw[p][i])
            if case is not None:
                r["case"] = int(case[i])
            return r

        s.worst.add(np.where(monte, bad, -np.inf), row)
    key = trc * len(ctl) + ctc
    uniq, first = np.unique(key, return_index=True)
    for u in uniq[np.argsort(first)]:  # groups in order of first appearance
        a, c = divmod(int(u), len(ctl))
        g = s.groups[(trl[a], ctl[c])]
        m = key == u
        g.rows += int(m.sum())
        for i, n in enumerate(np.bincount(stc[m], minlength=len(stl))):
            g.status[stl[i]] = g.status.get(stl[i], 0) + int(n)
        if g.ideal is None and case is not None and np.any(m & ~monte):
            i0 = np.flatnonzero(m & ~monte)[0]
            g.ideal = {k: float(vals[k][i0]) for k in metrics}
        mm = m & monte
        n_mm = int(mm.sum())
        if g.filled + n_mm > g.monte:
            raise RuntimeError(f"the rows of {s.out} changed while the report read them; run `ukdyn sweep --report` again")
        for k in metrics:
            g.values[k][g.filled : g.filled + n_mm] = vals[k][mm]
        g.filled += n_mm
        if prim is not None:
            g.worst.add(np.where(mm, bad, -np.inf), row)
            ok, failed = mm & fin & keep, mm & ~fin & keep
            g.pts.append(vals[prim][ok])
            for p in perts:
                g.pts_x[p].append(xs[p][ok])
                g.bad_x[p].append(xs[p][failed])


def _scan(reader: ResultReader) -> _Stats:
    """One pass over the stored rows, a row group of the needed columns at a time."""
    import pyarrow as pa

    fields = [f for f in reader.schema if f.name != "message" and not _is_list(f.type)]
    text = {f.name for f in fields if pa.types.is_string(f.type)}
    metrics = [
        f.name
        for f in fields
        if f.name not in _ID_COLUMNS
        and not f.name.startswith(_PREFIXES)
        and f.name not in text
        and (pa.types.is_integer(f.type) or pa.types.is_floating(f.type))
    ]
    perts = [f.name for f in fields if f.name.startswith(_PREFIXES)]
    has_case = "case" in {f.name for f in fields}
    s = _Stats(reader.num_rows, metrics, perts, has_case)
    s.out = reader.out
    ids = ["trajectory", "controller", *(["case"] if has_case else [])]
    # first the groups (order of first appearance) and their Monte-Carlo rows, so that each metric's
    # values go straight into one array of the right size (no pieces to concatenate)
    for batch in reader.batches(ids):
        trc, trl = _codes(batch.column("trajectory"))
        ctc, ctl = _codes(batch.column("controller"))
        monte = batch.column("case").to_numpy(zero_copy_only=False) >= 0 if has_case else np.ones(batch.num_rows, bool)
        key = trc * len(ctl) + ctc
        uniq, first = np.unique(key, return_index=True)
        for u in uniq[np.argsort(first)]:
            a, c = divmod(int(u), len(ctl))
            g = s.groups.get((trl[a], ctl[c]))
            if g is None:
                g = s.groups[(trl[a], ctl[c])] = _Group(f"{trl[a]}/{ctl[c]}", metrics, perts)
            g.monte += int(np.count_nonzero(monte[key == u]))
    for g in s.groups.values():
        g.values = {k: np.empty(g.monte) for k in metrics}
    wanted = ["rollout", *ids, "status_name", *metrics, *perts]
    offset = 0
    for batch in reader.batches(list(dict.fromkeys(wanted))):
        _add_batch(s, batch, offset)
        offset += batch.num_rows
    if any(g.filled != g.monte for g in s.groups.values()):
        raise RuntimeError(f"the rows of {s.out} changed while the report read them; run `ukdyn sweep --report` again")
    return s


def summarize(stats: _Stats, manifest: dict) -> dict:
    """The content of ``summary.json``.

    Parameters
    ----------
    stats : _Stats
        The rows as reduced by one pass over the output directory.
    manifest : dict
        The sweep's ``manifest.json``.

    Returns
    -------
    dict
    """
    metrics, prim = stats.metrics, stats.prim
    groups: dict = {}
    for grp in stats.groups.values():
        g: dict = {"rollouts": grp.rows, "status": grp.status_counts()}
        if grp.ideal is not None:
            g["ideal"] = grp.ideal
        for k in metrics:
            v = grp.values[k]
            fin = v[np.isfinite(v)]  # a copy: the median and the percentile reorder it (after the mean)
            if fin.size:
                mean, top, bottom = float(np.mean(fin)), float(np.max(fin)), float(np.min(fin))
                median = float(np.median(fin, overwrite_input=True))
                p95 = float(np.percentile(fin, 95, overwrite_input=True))
                g[k] = {"finite": int(fin.size), "median": median, "mean": mean, "p95": p95, "worst": top, "best": bottom}
            else:
                g[k] = {"finite": 0}
            del fin
        groups[grp.key] = g
    worst = stats.worst.rows if prim is not None else []
    if prim is not None:
        for grp in stats.groups.values():
            groups[grp.key]["worst_cases"] = grp.worst.rows
    return _json_safe(
        {
            "study": manifest.get("study"),
            "kind": manifest.get("kind"),
            "fingerprint": manifest.get("fingerprint"),
            "rollouts": stats.n,
            "expected_rollouts": manifest.get("n_rows"),
            "complete": bool(manifest.get("complete")),
            "status": {k: n for k, n in sorted(stats.status.items()) if n},
            "primary_metric": prim,
            "metrics": metrics,
            "perturbations": stats.perts,
            "groups": groups,
            "worst_cases": worst,
            "engine": manifest.get("engine", []),
            "run": manifest.get("run", {}),
            "perturbation_specs": manifest.get("perturbations", {}),
        }
    )


def _figures(stats: _Stats, summary: dict, out: Path) -> list[str]:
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
    groups = list(stats.groups.values())
    if metrics:
        ncol = min(3, len(metrics))
        nrow = -(-len(metrics) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.4 * nrow), squeeze=False)
        for ax, k in zip(axes.flat, metrics):
            # the finite Monte-Carlo values, group after group: only order-free statistics of it are used
            fin_all = np.concatenate([g.values[k][np.isfinite(g.values[k])] for g in groups])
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
            for g in groups:
                v = g.values[k][np.isfinite(g.values[k])]
                if v.size:
                    ax.hist((v - shift) / scale, bins=bins, histtype="step", lw=1.4, label=f"{g.key} (n={v.size})")
            if logx:
                ax.set_xscale("log")
            else:
                ax.ticklabel_format(axis="x", useOffset=False, style="sci", scilimits=(-3, 4))
            nf = sum(int(np.sum(~np.isfinite(g.values[k]))) for g in groups)
            del fin_all
            ax.set(title=k + (f"  ({nf} failed/diverged not shown)" if nf else ""), xlabel=xlabel, ylabel="rollouts")
            ax.title.set_fontsize(9)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.set_visible(False)
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"{summary['study']}: distribution over {stats.monte} rollouts", fontsize=10)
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
        shown_pos = [x for x in shown if x > 0]
        if shown_pos and max(shown_pos) / min(shown_pos) > 100:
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
        n_all, thin = stats.n, stats.thin
        for p in summary["perturbations"]:
            fig, ax = plt.subplots(figsize=(6, 4))
            for g in groups:
                x, y = np.concatenate(g.pts_x[p]), np.concatenate(g.pts)
                ax.plot(x, y, ".", ms=3, alpha=0.6, label=g.key, rasterized=True)  # SVG: one bitmap,
                # not ~10^4 markers (a few ms instead of ~0.4 s per figure)
                xb = np.concatenate(g.bad_x[p])
                if xb.size:
                    ax.plot(
                        xb,
                        np.full(xb.size, stats.prim_max if np.isfinite(stats.prim_max) else 1),
                        "x",
                        color="C3",
                        label=f"{g.key} failed",
                    )
            if stats.prim_positive and np.isfinite(stats.prim_max):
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
    reader = ResultReader(out)
    stats = _scan(reader)
    summary = summarize(stats, reader.manifest)
    files: list[str] = []
    if figures:
        try:
            files = _figures(stats, summary, out / "figures")
        except Exception as exc:  # noqa: BLE001 - keep the summary, report the figure problem
            summary["figures_error"] = f"{type(exc).__name__}: {exc}"
            warnings.warn(f"sweep figures not written: {summary['figures_error']}", RuntimeWarning, stacklevel=2)
    summary["files"] = files
    _atomic_bytes(out / "summary.json", json.dumps(summary, indent=1).encode())
    return summary
