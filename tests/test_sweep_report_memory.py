"""The sweep report's memory does not grow with the rows beyond one float64 per row and metric.

A synthetic sweep directory (a tracking study's columns plus an error history per row) at two
sizes; write_report reads it a row group of the summarized columns at a time (never the
histories), and its traced peak grows by at most a few float64 per row and metric (the exact
medians keep each metric's values), where reading the table whole grows by the whole row.  Its
summary is checked against NumPy on the full columns.
"""

import json
import tracemalloc

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from ukdyn.sweep import storage, write_report  # noqa: E402
from ukdyn.sweep.report import _ID_COLUMNS  # noqa: E402

METRICS = ("x_rms", "y_rms", "final_error")
HISTORY = 24  # floats of history per row (192 bytes: more than the summarized columns together)


def _sweep_dir(path, n: int):
    rng = np.random.default_rng(n)
    cols = {
        "rollout": np.arange(n, dtype=np.int64),
        "trajectory": np.where(np.arange(n) < n // 2, "ellipse", "eight").astype(object),
        "grid": np.zeros(n, np.int64),
        "run": np.arange(n, dtype=np.int64),
        "parameters.m": 1 + 0.05 * rng.standard_normal(n),
        "q0.y": 1e-4 * rng.standard_normal(n),
        **{k: rng.lognormal(-9, 1, n) for k in METRICS},
        "status": np.zeros(n, np.int64),
        "status_name": np.array(["ok"] * n, dtype=object),
        "fail_time": np.full(n, np.nan),
        "controller": np.array(["paper"] * n, dtype=object),
    }
    cols["y_rms"][7] = np.nan  # a diverged rollout
    cols["status_name"][7] = "diverged"
    table = storage.to_table(cols)
    hist = storage.ListColumn([np.full(HISTORY, i % 97, float) for i in range(n)]).arrow()
    table = table.append_column("error_history", hist)
    path.mkdir()
    pq.write_table(table, path / "results.parquet", compression="zstd", row_group_size=storage._ROW_GROUP)
    man = {"format": storage.FORMAT, "study": "synthetic", "kind": "tracking", "n_rows": n, "complete": True}
    (path / "manifest.json").write_text(json.dumps(man))
    return cols


def _traced_peak(path) -> int:
    tracemalloc.start()
    try:
        write_report(path, figures=False)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_report_memory_per_row_is_one_float_per_metric(tmp_path, monkeypatch):
    small, large = storage._ROW_GROUP, 3 * storage._ROW_GROUP  # whole row groups: the same per-batch memory
    _sweep_dir(tmp_path / "s", small)
    cols = _sweep_dir(tmp_path / "l", large)
    seen: list[tuple[int, tuple]] = []
    batches = storage.ResultReader.batches

    def spy(self, columns):
        for b in batches(self, columns):
            seen.append((b.num_rows, tuple(columns)))
            yield b

    monkeypatch.setattr(storage.ResultReader, "batches", spy)
    _traced_peak(tmp_path / "s")  # imports and caches outside the measurement
    peaks = [_traced_peak(tmp_path / "s"), _traced_peak(tmp_path / "l")]
    per_row = (peaks[1] - peaks[0]) / (large - small)
    # the values of each metric (8 bytes per row: 24 for 3 metrics) and a transient copy of one
    # group's values of one metric (4.5): 30 measured; reading the table whole traced 69 (and held
    # the columns, 101 bytes per row without the history, in Arrow's untraced memory)
    assert per_row <= 8 * (len(METRICS) + 2), per_row
    # a row group at a time, never the history (nor the ids the summary does not use)
    assert max(n for n, _ in seen) <= storage._ROW_GROUP
    assert all("error_history" not in c and "grid" not in c and "fail_time" not in c for _, c in seen)
    # the summary against NumPy on the whole columns
    s = json.loads((tmp_path / "l" / "summary.json").read_text())
    assert s["rollouts"] == large and s["status"] == {"diverged": 1, "ok": large - 1}
    assert s["metrics"] == list(METRICS) and s["perturbations"] == ["parameters.m", "q0.y"]
    assert set(_ID_COLUMNS) & set(s["metrics"]) == set()
    half = large // 2
    for key, sl in (("ellipse/paper", slice(0, half)), ("eight/paper", slice(half, large))):
        g = s["groups"][key]
        assert g["rollouts"] == half
        for k in METRICS:
            v = cols[k][sl]
            v = v[np.isfinite(v)]
            assert g[k]["finite"] == v.size
            assert g[k]["median"] == float(np.median(v)) and g[k]["mean"] == float(np.mean(v))
            assert g[k]["p95"] == float(np.percentile(v, 95)) and g[k]["worst"] == float(np.max(v))
    # the worst cases: the diverged rollout first, then the largest y_rms in rollout order
    y = np.where(np.isfinite(cols["y_rms"]), cols["y_rms"], np.inf)
    order = np.argsort(-y, kind="stable")[:10]
    assert [w["rollout"] for w in s["worst_cases"]] == order.tolist()
    assert s["worst_cases"][0]["status"] == "diverged" and s["worst_cases"][0]["y_rms"] == "nan"
    assert s["worst_cases"][1]["parameters.m"] == float(cols["parameters.m"][order[1]])
