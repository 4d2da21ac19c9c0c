"""Results to files other tools read: MATLAB ``.mat`` and HDF5, with units and metadata.

:func:`export_mat` writes a ``.mat`` file (``scipy.io.savemat``, MATLAB 5
format, readable by MATLAB and Octave); :func:`export_hdf5` writes an HDF5
file (``h5py``, the ``export`` extra) whose datasets carry ``units``,
``columns`` and ``description`` attributes and use ``t`` as their time
dimension scale.  Both take a :class:`~ukdyn.SimulationResult`, a
:class:`~ukdyn.tracking_run.TrackingRun` (one run of the paper's study,
with its reference and v of Eq. (61)), or a mapping of names to either (the
paper's study: ``{"ellipse": run, "eight": run}``).

Layout (one result; a mapping puts each result in a MATLAB struct / HDF5 group
named after its key)::

    t        (N+1,)      s
    q        (N+1, n)    per coordinate (``units`` holds one unit per column)
    qd, qdd  (N+1, n)    unit/s, unit/s^2
    Qc       (N+1, n)    physical constraint force, Eq. (26)
    lam      (N+1, n_c)  Lagrange multipliers, Eq. (20)
    u        (N+1, n_u)  inputs (when a controller ran)
    residual_f, residual_g, residual_acc   constraint drift
    reference_*, v       (TrackingRun only) planned ξ, η, φ, γ and v = B_vu u

Units are SI.  ukdyn does not know the unit of a coordinate of an arbitrary
model: pass ``coordinate_units={"x": "m", "theta": "rad"}`` (and
``input_units``); a unit that is not known is written as ``"unknown"``, never
guessed.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from .errors import ModelError, OutputExistsError
from .simulate import SimulationResult

__all__ = ["Variable", "result_variables", "export_mat", "export_hdf5", "software_versions", "PAPER_REFERENCE"]

PAPER_REFERENCE = (
    "C. M. Pappalardo and D. Guida, On the dynamics and control of underactuated nonholonomic "
    "mechanical systems and applications to mobile robots, Springer-Verlag GmbH Germany, "
    "published online 15 November 2018"
)
"""The paper ukdyn implements (written into every file's metadata)."""

UNKNOWN = "unknown"

_TRACKING_COORD_UNITS = {"x": "m", "y": "m", "theta": "rad"}
_TRACKING_INPUT_UNITS = {"u1": "N m", "u2": "N m"}
_REFERENCE = {
    "xi": ("m", "planned x, ξ(γ(t))"),
    "eta": ("m", "planned y, η(γ(t))"),
    "phi": ("rad", "planned heading φ(t), Eq. (57)"),
    "gamma": ("1", "curve parameter γ(t)"),
}


@dataclass(frozen=True)
class Variable:
    """One exported array.

    Attributes
    ----------
    data : ndarray
        Time-major: shape (N+1,) or (N+1, k).
    units : tuple of str
        One unit per column (one entry for a 1-D array).  Files store a
        string for 1-D data and a list of strings (one per column, also for a
        single column) for 2-D data.
    description : str
    columns : tuple of str
        Column names (empty for a 1-D array).
    """

    data: np.ndarray
    units: tuple[str, ...]
    description: str
    columns: tuple[str, ...] = ()


def _velocity_unit(u: str, power: int) -> str:
    if u == UNKNOWN:
        return UNKNOWN
    base = "" if u == "1" else u
    suffix = "/s" if power == 1 else "/s^2"
    return f"{base}{suffix}" if base else f"1{suffix}"


def _force_unit(u: str) -> str:
    """Unit of the generalized force conjugate to a coordinate of unit ``u`` (J/u)."""
    return {"m": "N", "rad": "N m", "1": "J"}.get(u, UNKNOWN if u == UNKNOWN else f"J/{u}")


def _tracking_run_type():
    from .tracking_run import TrackingRun  # lazy: export does not load planning

    return TrackingRun


def _check_names(kind: str, given: Mapping[str, str] | None, known: tuple[str, ...]) -> dict[str, str]:
    given = dict(given or {})
    for k, v in given.items():
        if not isinstance(k, str) or not isinstance(v, str):
            raise ModelError(f"{kind} must map names to unit strings, got {k!r}: {v!r}")
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ModelError(f"{kind} names {unknown} are not in the result's names {list(known)}; check the spelling")
    return given


def result_variables(
    result: SimulationResult, *, coordinate_units: Mapping[str, str] | None = None, input_units: Mapping[str, str] | None = None
) -> dict[str, Variable]:
    """The arrays of a result with their units, as :class:`Variable` objects.

    Parameters
    ----------
    result : SimulationResult or TrackingRun
    coordinate_units : mapping of str to str, optional
        Unit of each coordinate by name (``{"x": "m", "theta": "rad"}``); a
        TrackingRun of the unicycle has x, y in m and θ in rad already.
    input_units : mapping of str to str, optional
        Unit of each input by name.

    Returns
    -------
    dict of str to Variable

    Raises
    ------
    ModelError
        A unit given for a name the result does not have.
    TypeError
        ``result`` is neither a SimulationResult nor a TrackingRun.
    """
    TrackingRun = _tracking_run_type()
    run = None
    if isinstance(result, TrackingRun):
        run, result = result, result.result
    if not isinstance(result, SimulationResult):
        raise TypeError(f"export needs a SimulationResult or a TrackingRun, got {type(result).__name__}")
    n, nv = result.q.shape[1], result.qd.shape[1]
    names = tuple(result.coordinate_names) or tuple(f"q{i + 1}" for i in range(nv))
    # a Lie-group configuration (ukdyn.multibody, quaternions: nq ≠ nv): q has its own columns, and
    # coordinate_names name the velocities v; units given by name apply to either list
    qnames = names if n == nv else (tuple(result.info.get("configuration_names", ())) or tuple(f"q{i + 1}" for i in range(n)))
    if len(qnames) != n:
        raise ModelError(f"the result's q has {n} columns but {len(qnames)} configuration names")
    cu = dict(_TRACKING_COORD_UNITS) if run is not None else {}
    cu.update(_check_names("coordinate_units", coordinate_units, names if n == nv else names + qnames))
    qu = tuple(cu.get(nm, UNKNOWN) for nm in names)
    vel = "generalized velocities q'" if n == nv else "velocities v (Lie-group configuration, q' ≠ v)"
    acc = "generalized accelerations q''" if n == nv else "accelerations v'"
    out = {
        "t": Variable(np.asarray(result.t, float), ("s",), "time t^i of the grid, Eq. (93)"),
        "q": Variable(
            result.q, qu if n == nv else tuple(cu.get(nm, UNKNOWN) for nm in qnames), "generalized coordinates q", qnames
        ),
        "qd": Variable(result.qd, tuple(_velocity_unit(u, 1) for u in qu), vel, names),
        "qdd": Variable(result.qdd, tuple(_velocity_unit(u, 2) for u in qu), acc, names),
        "Qc": Variable(result.Qc, tuple(_force_unit(u) for u in qu), "physical constraint force Q_c, Eq. (26)", names),
    }
    if result.lam.size:
        k = result.lam.shape[1]
        out["lam"] = Variable(
            result.lam,
            (UNKNOWN,) * k,
            "Lagrange multipliers λ of the physical constraints, Eq. (20) (unit set by each constraint's scaling)",
            tuple(f"lambda{i + 1}" for i in range(k)),
        )
    if result.u is not None:
        k = result.u.shape[1]
        inames = tuple(result.input_names) or tuple(f"u{i + 1}" for i in range(k))
        iu = dict(_TRACKING_INPUT_UNITS) if run is not None else {}
        iu.update(_check_names("input_units", input_units, inames))
        out["u"] = Variable(result.u, tuple(iu.get(nm, UNKNOWN) for nm in inames), "inputs u applied", inames)
    elif input_units:
        raise ModelError(f"input_units {dict(input_units)} given, but the result has no inputs")
    if result.residual_f is not None:
        k = result.residual_f.shape[1]
        out["residual_f"] = Variable(
            result.residual_f,
            (UNKNOWN,) * k,
            "holonomic constraint values f(q, t) (position drift)",
            tuple(f"f{i + 1}" for i in range(k)),
        )
    if result.residual_g is not None:
        k = result.residual_g.shape[1]
        ru = ("m/s",) * k if run is not None else (UNKNOWN,) * k
        out["residual_g"] = Variable(
            result.residual_g, ru, "velocity-level residuals (f_q q' + f_t, g(q, q', t))", tuple(f"g{i + 1}" for i in range(k))
        )
    out["residual_acc"] = Variable(result.residual_acc, (UNKNOWN,), "||A q'' - b|| (rows of mixed units)")
    if run is not None:
        for key, (unit, desc) in _REFERENCE.items():
            if key in run.reference:
                out[f"reference_{key}"] = Variable(np.asarray(run.reference[key], float), (unit,), desc)
        out["v"] = Variable(run.v, ("N m", "N m"), "v = B_vu u: longitudinal and angular control, Eq. (61)", ("v1", "v2"))
    return out


def software_versions() -> dict[str, str]:
    """Versions of Python, ukdyn and the numerical libraries, and the platform."""
    import matplotlib
    import scipy
    import sympy

    from . import __version__

    return {
        "ukdyn": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "sympy": sympy.__version__,
        "matplotlib": matplotlib.__version__,
        "platform": platform.platform(),
    }


def _metadata(result, extra: Mapping[str, object] | None) -> dict[str, object]:
    TrackingRun = _tracking_run_type()
    res = result.result if isinstance(result, TrackingRun) else result
    meta: dict[str, object] = {
        "title": "ukdyn simulation result",
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "references": PAPER_REFERENCE,
        "conventions": "time-major arrays (row i is t^i); SI units",
    }
    if isinstance(res, SimulationResult):
        meta.update({"method": res.method, "status": int(res.status), "message": res.message, "n_steps": int(res.t.size - 1)})
        if res.t.size > 1:
            meta["dt"] = float(res.t[1] - res.t[0])
            meta["t_final"] = float(res.t[-1])
    if isinstance(result, TrackingRun):
        meta.update({"trajectory": result.name, "x_rms_eq100": result.x_rms, "y_rms_eq100": result.y_rms, "rms_unit": "m"})
    meta.update({f"version_{k}": v for k, v in software_versions().items()})
    for k, v in (extra or {}).items():
        if not (isinstance(k, str) and re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", k)):
            raise ModelError(f"metadata key {k!r} must be an identifier (letters, digits, _), e.g. 'seed'")
        if not isinstance(v, (str, int, float, bool)):
            raise ModelError(f"metadata value of {k!r} must be str, int, float or bool, got {type(v).__name__}")
        meta[k] = v
    return meta


def _collect(results, coordinate_units, input_units) -> dict[str | None, tuple[dict[str, Variable], object]]:
    """{group name or None: (variables, result)}; None for a single result at the top level."""
    if isinstance(results, Mapping):
        if not results:
            raise ModelError("nothing to export: the mapping of results is empty")
        out: dict[str | None, tuple[dict[str, Variable], object]] = {}
        for name, r in results.items():
            if not (isinstance(name, str) and re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,30}", name)):
                raise ModelError(
                    f"result name {name!r} must be a MATLAB identifier (a letter, then letters, "
                    "digits or _, at most 31 characters), e.g. 'eight_rounded_ics'"
                )
            out[name] = (result_variables(r, coordinate_units=coordinate_units, input_units=input_units), r)
        return out
    return {None: (result_variables(results, coordinate_units=coordinate_units, input_units=input_units), results)}


def _target(path: str | os.PathLike, suffixes: tuple[str, ...], overwrite: bool) -> Path:
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ModelError(f"file name {p} must end in {' or '.join(suffixes)}")
    if p.exists() and not overwrite:
        raise OutputExistsError(f"{p} exists; pass overwrite=True or choose another name")
    if p.exists() and p.is_dir():
        raise OutputExistsError(f"{p} is a directory; choose a file name")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def _replace(tmp: Path, p: Path) -> Path:
    os.replace(tmp, p)
    return p


def _unit_value(var: Variable, dtype=object):
    """A string for 1-D data, one string per column (also for one column) for 2-D data."""
    return var.units[0] if var.data.ndim == 1 else np.array(var.units, dtype=dtype)


def export_mat(
    results,
    path: str | os.PathLike,
    *,
    coordinate_units: Mapping[str, str] | None = None,
    input_units: Mapping[str, str] | None = None,
    metadata: Mapping[str, object] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a MATLAB ``.mat`` file (version 5, ``scipy.io.savemat``).

    For one result the arrays are top-level variables (``load run.mat;
    plot(t, q(:, 1))``); ``units`` and ``columns`` are structs with the same
    field names (a char array, or a cell array with one unit per column), and
    ``metadata`` a struct.  For a mapping, every result is a struct named after
    its key holding the same fields (``ellipse.q``) and its own ``metadata``
    (method, status, message, Δt, T); the top-level ``metadata`` holds what
    the runs share (references, software versions, ``metadata=``).

    Parameters
    ----------
    results : SimulationResult, TrackingRun or mapping of str to either
    path : path ending in ``.mat``
    coordinate_units, input_units : mapping, optional
        See :func:`result_variables`.
    metadata : mapping of str to str/int/float/bool, optional
        Extra entries of the ``metadata`` struct (e.g. the run's settings).
    overwrite : bool

    Returns
    -------
    Path

    Raises
    ------
    OutputExistsError
        ``path`` exists and not ``overwrite``.
    ModelError
        Bad name, unit or metadata.
    """
    from scipy.io import savemat

    p = _target(path, (".mat",), overwrite)
    groups = _collect(results, coordinate_units, input_units)
    first = next(iter(groups.values()))[1]
    meta = _metadata(first, metadata)
    per_run: dict[str | None, dict[str, object]] = {}
    if None not in groups:
        # each run's method, status, Δt, T (and RMS of a TrackingRun) go into its own struct: the file-level
        # struct once carried the first run's, e.g. status 0 for a mapping whose second run had diverged
        common = set(_metadata(None, metadata))
        per_run = {name: {k: v for k, v in _metadata(r, None).items() if k not in common} for name, (_, r) in groups.items()}
        meta = {k: v for k, v in meta.items() if k in common}
        meta["title"] = "ukdyn simulation results"
        meta["results"] = ", ".join(name for name in groups if name is not None)  # all named here

    def block(variables: dict[str, Variable]) -> dict:
        d: dict = {k: v.data for k, v in variables.items()}
        d["units"] = {k: _unit_value(v) for k, v in variables.items()}
        d["columns"] = {k: np.array(v.columns, dtype=object) for k, v in variables.items() if v.columns}
        d["description"] = {k: v.description for k, v in variables.items()}
        return d

    if None in groups:
        mdict = block(groups[None][0])
    else:
        mdict = {name: {**block(v), "metadata": per_run[name]} for name, (v, _) in groups.items()}
    mdict["metadata"] = meta
    tmp = p.with_name(f".{p.name}.tmp")
    try:
        savemat(str(tmp), mdict, do_compression=True, oned_as="column", long_field_names=True)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return _replace(tmp, p)


def export_hdf5(
    results,
    path: str | os.PathLike,
    *,
    coordinate_units: Mapping[str, str] | None = None,
    input_units: Mapping[str, str] | None = None,
    metadata: Mapping[str, object] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write an HDF5 file (``h5py``; ``pip install 'ukdyn[export]'``).

    Every dataset has the attributes ``units`` (a string, or one string per
    column), ``description`` and, for 2-D data, ``columns``; ``t`` is attached
    as the dimension scale of axis 0.  The file's root attributes hold the
    metadata (method, status, Δt, T, software versions, the paper's
    reference, and ``metadata``).  A mapping puts each result in a group
    named after its key.

    Parameters
    ----------
    results, path, coordinate_units, input_units, metadata, overwrite
        As in :func:`export_mat`; ``path`` ends in ``.h5`` or ``.hdf5``.

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        h5py is not installed (names the extra).
    OutputExistsError, ModelError
        As in :func:`export_mat`.
    """
    try:
        import h5py
    except ImportError as exc:  # pragma: no cover - exercised only without h5py
        raise ImportError("HDF5 export needs h5py: pip install 'ukdyn[export]'") from exc

    p = _target(path, (".h5", ".hdf5"), overwrite)
    groups = _collect(results, coordinate_units, input_units)
    first = next(iter(groups.values()))[1]
    meta = _metadata(first, metadata)
    str_dt = h5py.string_dtype()
    tmp = p.with_name(f".{p.name}.tmp")
    try:
        with h5py.File(tmp, "w") as f:
            if None not in groups:  # the root holds what the runs share; each group its own status, Δt, T
                common = set(_metadata(None, metadata))
                meta = {k: v for k, v in meta.items() if k in common}
                meta["title"] = "ukdyn simulation results"
                meta["results"] = ", ".join(name for name in groups if name is not None)  # all named here
            for k, v in meta.items():
                f.attrs[k] = v
            for name, (variables, res) in groups.items():
                g = f if name is None else f.create_group(name)
                if name is not None:
                    for k, v in _metadata(res, None).items():
                        if k not in ("created", "references", "conventions") and not k.startswith("version_"):
                            g.attrs[k] = v
                tds = g.create_dataset("t", data=variables["t"].data)
                tds.make_scale("t")
                for key, var in variables.items():
                    ds = tds if key == "t" else g.create_dataset(key, data=var.data, compression="gzip")
                    ds.attrs["units"] = _unit_value(var, str_dt)
                    ds.attrs["description"] = var.description
                    if var.columns:
                        ds.attrs["columns"] = np.array(var.columns, dtype=str_dt)
                    if key != "t":
                        ds.dims[0].attach_scale(tds)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return _replace(tmp, p)
