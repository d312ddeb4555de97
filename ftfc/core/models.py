"""Linear models with their labels, and the paper's lateral model.

A :class:`LinearModel` never travels as a bare ``(A, B, C, D)`` tuple: it carries the names and
units of its states, inputs and outputs and, when it comes from a trimmed flight condition, the
trim point it was taken about. Angles are in rad and rates in rad/s.

The paper's model (Design of Fault Tolerant Flight Control System, eq. 28-31) is
:func:`paper_model`, with the LQR gain of eq. (31) in :data:`PAPER_K_LQR`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from ftfc.core.errors import ModelError

__all__ = [
    "LinearModel",
    "paper_model",
    "PAPER_A",
    "PAPER_B",
    "PAPER_K_LQR",
    "PAPER_U",
    "LATERAL_STATES",
    "LATERAL_INPUTS",
    "zoh",
]

LATERAL_STATES = ("beta", "p", "r", "phi")
LATERAL_STATE_UNITS = ("rad", "rad/s", "rad/s", "rad")
LATERAL_INPUTS = ("aileron", "rudder")
LATERAL_INPUT_UNITS = ("rad", "rad")

#: Lateral model of a very large four-engined cargo jet, paper eq. (30a); states (beta, p, r, phi).
PAPER_A = np.array(
    [
        [-0.056, 0.0, -1.0, 0.039],
        [-1.05, -0.47, 0.39, 0.0],
        [0.6, -0.032, -0.115, 0.0],
        [0.0, 1.0, 0.0, 0.0],
    ]
)
#: Input matrix, paper eq. (30b); inputs (aileron, rudder).
PAPER_B = np.array([[0.0, 0.012], [0.14, 0.15], [0.008, -0.48], [0.0, 0.0]])
#: State-feedback gain as printed in the paper, eq. (31). It is not lqr(A, B, I, I), and no
#: diagonal weighting we tried reproduces it, so paper mode uses it as printed.
PAPER_K_LQR = np.array(
    [
        [-6.1901, 0.8445, 6.3872, 0.4051],
        [2.7725, -0.1573, -3.4317, -0.0128],
    ]
)
#: Constant input vector of eq. (32).
PAPER_U = np.array([1.0, 1.0])


def _as_matrix(name: str, value: Any, rows: int | None, cols: int | None) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.size == 0:
        arr = np.zeros((rows or 0, cols or 0))
    if arr.ndim != 2:
        raise ModelError(f"matrix {name} must be 2-D, got shape {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise ModelError(f"matrix {name} has {arr.shape[0]} rows, expected {rows}")
    if cols is not None and arr.shape[1] != cols:
        raise ModelError(f"matrix {name} has {arr.shape[1]} columns, expected {cols}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"matrix {name} has non-finite entries")
    arr.setflags(write=False)
    return arr


def _labels(kind: str, given: Sequence[str] | None, n: int, default: str) -> tuple[str, ...]:
    if given is None:
        return tuple(f"{default}{i + 1}" for i in range(n))
    labels = tuple(str(x) for x in given)
    if len(labels) != n:
        raise ModelError(f"{kind} has {len(labels)} entries for {n} {default}s")
    return labels


@dataclass(frozen=True)
class LinearModel:
    """A labelled linear time-invariant model ``x' = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    A, B, C, D : array_like
        State, input, output and feedthrough matrices. ``D`` defaults to zeros.
    state_names, input_names, output_names : sequence of str, optional
        Labels; default ``x1..``, ``u1..``, ``y1..``.
    state_units, input_units, output_units : sequence of str, optional
        Units of each entry (``"rad"``, ``"rad/s"``, ...); default ``"-"``.
    trim : mapping of str to float, optional
        The operating point the model was taken about, names carrying units
        (``altitude_ft``, ``vc_kts``, ``alpha_rad``, ...). Empty for the paper's model.
    name : str
        A short description.
    dt : float
        0 for continuous time [s]; the sample time for a discrete model.
    info : mapping, optional
        Free-form provenance (how the model was obtained, deviations from a cross-check).
    B_measured : array_like (n, nd), optional
        Measured inputs: what acts on the plant without being commanded by the controller but
        is measured, e.g. the yaw moment of asymmetric engine thrust (the engines report their
        thrust). ``x' = A x + B u + B_measured d``. The observers take ``d`` as a known input
        beside ``u``; the controller does not use it. Default none (n x 0).
    measured_names, measured_units : sequence of str, optional
        Labels and units of ``d``; default ``d1..`` and ``"-"``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray | None = None
    D: np.ndarray | None = None
    state_names: Sequence[str] | None = None
    input_names: Sequence[str] | None = None
    output_names: Sequence[str] | None = None
    state_units: Sequence[str] | None = None
    input_units: Sequence[str] | None = None
    output_units: Sequence[str] | None = None
    trim: Mapping[str, float] = field(default_factory=dict)
    name: str = ""
    dt: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)
    B_measured: np.ndarray | None = None
    measured_names: Sequence[str] | None = None
    measured_units: Sequence[str] | None = None

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ModelError(f"matrix A must be square, got shape {A.shape}")
        n = A.shape[0]
        A = _as_matrix("A", A, n, n)
        B = _as_matrix("B", self.B, n, None)
        m = B.shape[1]
        C = _as_matrix("C", np.eye(n) if self.C is None else self.C, None, n)
        p = C.shape[0]
        D = _as_matrix("D", np.zeros((p, m)) if self.D is None else self.D, p, m)
        Bm = _as_matrix("B_measured", np.zeros((n, 0)) if self.B_measured is None
                        else self.B_measured, n, None)
        nd = Bm.shape[1]
        set_ = object.__setattr__
        for key, val in (("A", A), ("B", B), ("C", C), ("D", D), ("B_measured", Bm)):
            set_(self, key, val)
        set_(self, "measured_names", _labels("measured_names", self.measured_names, nd, "d"))
        set_(self, "measured_units", _labels("measured_units", self.measured_units or ("-",) * nd,
                                             nd, "d"))
        set_(self, "state_names", _labels("state_names", self.state_names, n, "x"))
        set_(self, "input_names", _labels("input_names", self.input_names, m, "u"))
        set_(self, "output_names", _labels("output_names", self.output_names, p, "y"))
        set_(self, "state_units", _labels("state_units", self.state_units or ("-",) * n, n, "x"))
        set_(self, "input_units", _labels("input_units", self.input_units or ("-",) * m, m, "u"))
        set_(self, "output_units", _labels("output_units", self.output_units or ("-",) * p, p, "y"))
        for kind in ("state_names", "input_names", "output_names", "measured_names"):
            labels = getattr(self, kind)
            if len(set(labels)) != len(labels):
                raise ModelError(f"{kind} are not unique: {list(labels)}")
        if self.dt < 0 or not np.isfinite(self.dt):
            raise ModelError(f"dt must be 0 (continuous) or a positive sample time, got {self.dt}")
        set_(self, "trim", dict(self.trim))
        set_(self, "info", dict(self.info))

    # -- sizes ---------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    @property
    def n_measured(self) -> int:
        """Number of measured (not commanded) inputs, the columns of ``B_measured``."""
        return self.B_measured.shape[1]

    def index(self, kind: str, name: str) -> int:
        """Position of a named ``state``, ``input`` or ``output``; :class:`ModelError` if absent."""
        labels = getattr(self, f"{kind}_names")
        try:
            return labels.index(name)
        except ValueError:
            raise ModelError(f"no {kind} named {name!r}; the model has {list(labels)}") from None

    # -- analysis ------------------------------------------------------------------------
    def poles(self) -> np.ndarray:
        """Eigenvalues of A [1/s], sorted by real part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(ev.real)]

    def lateral_modes(self) -> dict[str, dict[str, float]]:
        """Classify the eigenvalues of a lateral model as dutch roll, roll and spiral.

        The complex pair is the dutch roll, the faster real pole the roll subsidence and the
        slower real pole the spiral mode; models whose spectrum is not one pair and two real
        poles get generic names ``mode1..``.
        """
        ev = np.linalg.eigvals(self.A)
        complex_ = [e for e in ev if e.imag > 1e-9]
        real = sorted((e.real for e in ev if abs(e.imag) <= 1e-9), key=abs)
        out: dict[str, dict[str, float]] = {}

        def describe(e: complex) -> dict[str, float]:
            wn = abs(e)
            return {
                "real_1_s": float(e.real),
                "imag_rad_s": float(abs(e.imag)),
                "natural_frequency_rad_s": float(wn),
                "damping": float(-e.real / wn) if wn > 0 else 1.0,
                "time_constant_s": float(-1.0 / e.real) if e.real != 0 else float("inf"),
            }

        if len(complex_) == 1 and len(real) == 2:
            out["dutch_roll"] = describe(complex_[0])
            out["spiral"] = describe(complex(real[0]))
            out["roll"] = describe(complex(real[1]))
        else:
            for i, e in enumerate(sorted(ev, key=lambda z: z.real)):
                out[f"mode{i + 1}"] = describe(complex(e))
        return out

    # -- transformation ------------------------------------------------------------------
    def discretise(self, dt: float) -> LinearModel:
        """Exact zero-order-hold discretisation at sample time ``dt`` [s] (see :func:`zoh`)."""
        if self.dt:
            raise ModelError("model is already discrete")
        Ad, Bd = zoh(self.A, self.B, dt)
        Bm = zoh(self.A, self.B_measured, dt)[1] if self.n_measured else None
        return LinearModel(
            Ad, Bd, self.C, self.D, self.state_names, self.input_names, self.output_names,
            self.state_units, self.input_units, self.output_units, self.trim, self.name, dt,
            self.info, Bm, self.measured_names, self.measured_units,
        )

    def with_outputs(self, C: np.ndarray, names: Sequence[str], units: Sequence[str]) -> LinearModel:
        """The same dynamics with another output map (D set to zero)."""
        return LinearModel(
            self.A, self.B, C, None, self.state_names, self.input_names, names,
            self.state_units, self.input_units, units, self.trim, self.name, self.dt, self.info,
            self.B_measured, self.measured_names, self.measured_units,
        )

    # -- python-control ------------------------------------------------------------------
    @classmethod
    def from_statespace(cls, sys: Any, name: str = "", *,
                        state_units: Sequence[str] | None = None,
                        input_units: Sequence[str] | None = None,
                        output_units: Sequence[str] | None = None,
                        trim: Mapping[str, float] | None = None,
                        info: Mapping[str, Any] | None = None) -> LinearModel:
        """A labelled model from a python-control ``StateSpace``: matrices, labels, sample time.

        Labels are python-control's ``state_labels``, ``input_labels`` and ``output_labels``
        (``x[0]``, ``u[0]``, ... when it was given none). python-control carries no units: give
        them here (default ``"-"``), with the trim point the model was taken about. ``dt`` is 0
        for a continuous system (python-control's unspecified ``None`` counts as continuous); a
        discrete one with unspecified sample time (``dt=True``) is a :class:`ModelError`.
        Nothing here imports python-control: a system passed in already has it loaded.

        Parameters
        ----------
        sys : control.StateSpace
        name : str, optional
            Default the system's name.
        state_units, input_units, output_units : sequence of str, optional
        trim : mapping of str to float, optional
        info : mapping, optional
        """
        missing = [k for k in ("A", "B", "C", "D", "dt") if not hasattr(sys, k)]
        if missing:
            raise ModelError(f"expected a LinearModel or a python-control StateSpace, got "
                             f"{type(sys).__name__} (no {', '.join(missing)})")
        dt = sys.dt
        if dt is True:
            raise ModelError("the StateSpace is discrete with an unspecified sample time "
                             "(dt=True); give it one, e.g. control.ss(A, B, C, D, 0.01)")
        labels = {k: [str(x) for x in (getattr(sys, f"{k}_labels", None) or [])] or None
                  for k in ("state", "input", "output")}
        return cls(np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float),
                   np.asarray(sys.C, dtype=float), np.asarray(sys.D, dtype=float),
                   labels["state"], labels["input"], labels["output"],
                   state_units, input_units, output_units, dict(trim or {}),
                   name or str(getattr(sys, "name", "") or ""), 0.0 if dt is None else float(dt),
                   dict(info or {"source": "python-control StateSpace"}))

    def to_statespace(self) -> Any:
        """The model as a ``control.StateSpace`` with its state, input and output labels.

        Continuous when ``dt`` is 0, else discrete with sample time ``dt`` [s]. Units and the
        trim point do not travel (python-control has no place for them).
        """
        import control  # lazily: campaign workers never need it

        return control.ss(self.A, self.B, self.C, self.D, self.dt,
                          states=list(self.state_names), inputs=list(self.input_names),
                          outputs=list(self.output_names),
                          name=self.name.replace(".", "") or None)  # python-control refuses '.'

    # -- storage -------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, Any]:
        """The model as a flat dict of arrays (names and units as string arrays)."""
        out: dict[str, Any] = {"A": self.A, "B": self.B, "C": self.C, "D": self.D}
        for kind in ("state", "input", "output"):
            out[f"{kind}_names"] = np.array(getattr(self, f"{kind}_names"))
            out[f"{kind}_units"] = np.array(getattr(self, f"{kind}_units"))
        out["trim_names"] = np.array(list(self.trim.keys()), dtype=str)
        out["trim_values"] = np.array(list(self.trim.values()), dtype=float)
        out["dt"] = np.array(self.dt)
        out["name"] = np.array(self.name)
        if self.n_measured:
            out["B_measured"] = self.B_measured
            out["measured_names"] = np.array(self.measured_names)
            out["measured_units"] = np.array(self.measured_units)
        return out

    def save(self, path: str | Path, extra: Mapping[str, Any] | None = None) -> Path:
        """Write the model to ``.npz`` or MATLAB ``.mat`` (with ``extra`` arrays beside it)."""
        path = Path(path)
        data = self.to_arrays()
        data.update(extra or {})
        save_arrays(path, data)
        return path

    @classmethod
    def load(cls, path: str | Path) -> LinearModel:
        """Read a model written by :meth:`save`."""
        data = load_arrays(path)

        def strings(key: str) -> list[str]:
            return [str(s).strip() for s in np.atleast_1d(data[key]).ravel()]

        try:
            names = {f"{k}_{w}": strings(f"{k}_{w}") for k in ("state", "input", "output")
                     for w in ("names", "units")}
            trim_values = np.atleast_1d(data["trim_values"]).ravel()
            trim = dict(zip(strings("trim_names") if trim_values.size else [], map(float, trim_values)))
            name = strings("name")[0] if np.size(data.get("name", "")) else ""
            measured = ({"B_measured": data["B_measured"],
                         "measured_names": strings("measured_names"),
                         "measured_units": strings("measured_units")}
                        if "B_measured" in data else {})
            return cls(data["A"], data["B"], data["C"], data["D"], **names, trim=trim,
                       name=name, dt=float(np.squeeze(data.get("dt", 0.0))), **measured)
        except KeyError as exc:
            raise ModelError(f"{path}: missing array {exc.args[0]!r}; not a model written by ftfc") from None


def save_arrays(path: Path, data: Mapping[str, Any]) -> None:
    """Write named arrays to ``.npz`` or ``.mat``; any other suffix is a :class:`ModelError`."""
    path = Path(path)
    if path.suffix == ".npz":
        np.savez(path, **data)
    elif path.suffix == ".mat":
        import scipy.io  # here, not at the top: 0.1 s of every process's start-up otherwise

        scipy.io.savemat(path, dict(data), long_field_names=True)
    else:
        raise ModelError(f"{path}: unknown file type {path.suffix!r}; use .mat or .npz")


def load_arrays(path: str | Path) -> dict[str, Any]:
    """Read named arrays from ``.npz`` or ``.mat``."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    if path.suffix == ".mat":
        import scipy.io

        raw = scipy.io.loadmat(path)
        return {k: v for k, v in raw.items() if not k.startswith("__")}
    raise ModelError(f"{path}: unknown file type {path.suffix!r}; use .mat or .npz")


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation.

    ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]`` (Van Loan's block matrix exponential), so
    ``x[k+1] = Ad x[k] + Bd u[k]`` is exact for inputs held constant over each sample.
    """
    if not dt > 0:
        raise ModelError(f"sample time must be positive, got {dt}")
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n].copy(), E[:n, n:].copy()


def paper_model() -> LinearModel:
    """The paper's lateral model of a very large four-engined cargo jet, eq. (28)-(30).

    States (beta, p, r, phi) in rad and rad/s, inputs (aileron, rudder) in rad, all four states
    measured (C = I). The open loop is unstable (a spiral pole near +0.012 1/s), hence the LQR
    of eq. (31).
    """
    return LinearModel(
        PAPER_A, PAPER_B, np.eye(4), None,
        LATERAL_STATES, LATERAL_INPUTS, LATERAL_STATES,
        LATERAL_STATE_UNITS, LATERAL_INPUT_UNITS, LATERAL_STATE_UNITS,
        name="paper: very large four-engined cargo jet, lateral (eq. 30)",
        info={"source": "paper eq. (30a), (30b)"},
    )
