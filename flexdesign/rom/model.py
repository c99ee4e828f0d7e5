"""A reduced-order model: second-order matrices, state space, names and units; save / load.

Formats (one ``save`` / ``load`` pair, chosen by the suffix; each one entry of :data:`FORMATS`, added with
:func:`register_format`):

* ``.npz`` — arrays ``A B C D M K Dm`` plus ``input_names output_names units`` and the interface;
* ``.mat`` — the same variables (``scipy.io.savemat``, MATLAB-readable) plus the fields Simscape's
  Reduced Order Flexible Solid block takes: ``origins`` (interface frame origins, m, one row each),
  ``axes`` (their orientation, 3x3 each), ``stiffness`` and ``mass`` (the second-order K and M);
* ``.json`` — everything, nested lists.

State x = [r; r'] (r: interface DOFs in their frames, then modal amplitudes); u = the inputs; y =
displacement outputs: x' = A x + B u, y = C x + D u.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .discrete import zoh


@dataclass
class ReducedModel:
    M: np.ndarray
    K: np.ndarray
    Dm: np.ndarray  # damping matrix (second order)
    B_force: np.ndarray  # (n_r, n_inputs): generalised force per unit input
    C_disp: np.ndarray  # (n_outputs, n_r): output per unit reduced coordinate
    input_names: list
    output_names: list
    interface_names: list  # one per interface DOF ("platform.z", ...)
    origins: np.ndarray  # (n_frames, 3) m
    axes: np.ndarray  # (n_frames, 3, 3)
    frame_names: list
    units: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    sample_time: float | None = None  # s: a discrete-time model (zero-order hold), or None (continuous)
    # (problem, reduction) of a model just built, to expand kept modes onto the mesh; not saved
    expansion: tuple | None = field(default=None, repr=False, compare=False)
    # the model it was reduced from, as a harmonic response: omegas -> (outputs, inputs, frequencies); not saved
    reference: object = field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        return self.K.shape[0]

    @property
    def A(self) -> np.ndarray:
        n = self.n
        Minv = np.linalg.inv(self.M)
        return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.Dm]])

    @property
    def B(self) -> np.ndarray:
        return np.vstack([np.zeros_like(self.B_force), np.linalg.solve(self.M, self.B_force)])

    @property
    def C(self) -> np.ndarray:
        return np.hstack([self.C_disp, np.zeros_like(self.C_disp)])

    @property
    def D(self) -> np.ndarray:
        return np.zeros((self.C_disp.shape[0], self.B_force.shape[1]))

    def discrete_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd): the zero-order-hold update over the sample time."""
        if self.sample_time is None:
            raise ValueError("a continuous model has no discrete matrices")
        return zoh(self.A, self.B, self.sample_time)

    def discretised(self, sample_time: float) -> "ReducedModel":
        """The same model at a servo rate: x_{k+1} = Ad x_k + Bd u_k (zero-order hold), y = C x + D u."""
        from dataclasses import replace

        if not sample_time > 0:
            raise InputError(f"rom.discrete: got {sample_time!r} s (allowed a sample time > 0 s)")
        fastest = float(self.frequencies_hz().max())
        info = {**self.info, "sample_time_s": sample_time, "discretisation": "zero-order hold",
                "nyquist_hz": 0.5 / sample_time, "fastest_mode_hz": fastest}
        return replace(self, sample_time=float(sample_time), info=info, expansion=self.expansion, reference=self.reference)

    def frequency_response(self, omegas) -> np.ndarray:
        """(outputs, inputs, frequencies) complex: C_u (K - w^2 M + i w Dm)^-1 B_f at each omega (rad/s)."""
        return np.stack([self.C_disp @ np.linalg.solve(self.K - w**2 * self.M + 1j * w * self.Dm, self.B_force)
                         for w in np.atleast_1d(omegas)], axis=-1)

    def dc_gain(self) -> np.ndarray:
        """Static output per unit input: C_u K^-1 B_f."""
        return self.C_disp @ np.linalg.solve(self.K, self.B_force)

    def frequencies_hz(self) -> np.ndarray:
        import scipy.linalg as sla
        w2 = sla.eigh(self.K, self.M, eigvals_only=True)
        return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)

    def to_control(self):
        """The model as a python-control ``StateSpace`` (named inputs, outputs and states; python-control
        does not allow ``.`` in a signal name, so ``platform.z`` is ``platform_z`` there)."""
        import control

        def plain(names):
            return [n.replace(".", "_") for n in names]

        states = plain(self.interface_names) + [f"q{k + 1}" for k in range(self.n - len(self.interface_names))]
        states = states + [f"{s}_rate" for s in states]
        A, B = self.discrete_matrices() if self.sample_time else (self.A, self.B)
        return control.ss(A, B, self.C, self.D, *([self.sample_time] if self.sample_time else []),
                          inputs=plain(self.input_names), outputs=plain(self.output_names), states=states,
                          name=self.info.get("name") or "rom")

    # -- files ---------------------------------------------------------------------------------
    def arrays(self) -> dict:
        out = {"A": self.A, "B": self.B, "C": self.C, "D": self.D, "M": self.M, "K": self.K, "Dm": self.Dm,
               "B_force": self.B_force, "C_disp": self.C_disp, "origins": self.origins, "axes": self.axes}
        if self.sample_time:
            Ad, Bd = self.discrete_matrices()
            out |= {"Ad": Ad, "Bd": Bd, "Cd": self.C, "Dd": self.D, "sample_time": np.array(self.sample_time)}
        return out

    def save(self, path):
        """Write the model in the format its suffix names (:data:`FORMATS`); atomically (a temporary file,
        then a rename).  Returns what the writer says it built (an FMU: binary, platform, FMI types)."""
        path = Path(path)
        fmt = FORMATS.get(path.suffix.lower())
        if fmt is None or fmt.write is None:
            raise InputError(f"rom.out: ROM format must be one of {list(FORMATS)}, got {path.name!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        if not fmt.atomic:  # writes its own temporary file (an FMU's archive)
            return fmt.write(self, path)
        tmp = path.with_name(f".{path.name}.tmp{path.suffix.lower()}")
        try:
            built = fmt.write(self, tmp)
            tmp.replace(path)
            return built
        finally:
            tmp.unlink(missing_ok=True)

    def _meta(self) -> dict:
        return {"input_names": list(self.input_names), "output_names": list(self.output_names),
                "interface_names": list(self.interface_names), "frame_names": list(self.frame_names),
                "units": self.units, "info": self.info}


NAMES = ("input_names", "output_names", "interface_names", "frame_names")


@dataclass(frozen=True)
class Format:
    """One file format of a ROM: ``write(model, path)`` and ``read(path) -> (arrays, names, units, info)``
    (either may be None: an FMU is written for other tools and not read back)."""

    write: object = None
    read: object = None
    atomic: bool = True  # written to a temporary file by save() (else the writer makes its own)


FORMATS: dict[str, Format] = {}


def register_format(suffix: str, write=None, read=None, atomic: bool = True):
    """A ROM format, by its suffix: one entry (as meshio's ``register_format``)."""
    FORMATS[suffix] = Format(write, read, atomic)


def _write_npz(m: ReducedModel, path: Path):
    meta = m._meta()
    with open(path, "wb") as f:
        np.savez(f, **m.arrays(), **{k: np.array(meta[k]) for k in NAMES}, units=json.dumps(m.units),
                 info=json.dumps(m.info, default=_plain))


def _read_npz(path: Path):
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    return d, {k: [str(v) for v in d[k]] for k in NAMES}, json.loads(str(d["units"])), json.loads(str(d["info"]))


def _write_mat(m: ReducedModel, path: Path):
    from scipy.io import savemat

    meta = m._meta()
    savemat(path, {**m.arrays(), "stiffness": m.K, "mass": m.M, **{k: np.array(meta[k], dtype=object) for k in NAMES},
                   "units": json.dumps(m.units), "info": json.dumps(m.info, default=_plain)}, do_compression=True)


def _read_mat(path: Path):
    from scipy.io import loadmat

    d = loadmat(path)
    names = {k: [str(np.squeeze(v)) for v in np.ravel(d[k])] for k in NAMES}
    return d, names, json.loads(str(np.squeeze(d["units"]))), json.loads(str(np.squeeze(d["info"])))


def _write_json(m: ReducedModel, path: Path):
    path.write_text(json.dumps({**{k: v.tolist() for k, v in m.arrays().items()}, **m._meta()}, default=_plain,
                               indent=1))


def _read_json(path: Path):
    raw = json.loads(path.read_text())
    d = {k: np.array(raw[k], float) for k in ("M", "K", "Dm", "B_force", "C_disp", "origins", "axes")}
    return d, {k: raw[k] for k in NAMES}, raw["units"], raw["info"]


def _write_fmu(m: ReducedModel, path: Path):
    from .fmu import export

    return export(m, path)


def _read_fmu(path: Path):
    raise InputError(f"ROM file {str(path)!r}: an FMU is for other tools (fmpy, Simulink, OpenModelica); "
                     "load the .npz, .mat or .json written beside it")


register_format(".npz", _write_npz, _read_npz)
register_format(".mat", _write_mat, _read_mat)
register_format(".json", _write_json, _read_json)
register_format(".fmu", _write_fmu, _read_fmu, atomic=False)


def load(path) -> ReducedModel:
    """Read a ROM written by ``flexdesign rom`` (.npz, .mat or .json)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"ROM file {str(path)!r} does not exist")
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None or fmt.read is None:
        raise InputError(f"ROM file {str(path)!r}: unknown format; expected one of "
                         f"{[k for k, f in FORMATS.items() if f.read is not None]}")
    try:
        d, names, units, info = fmt.read(path)
        model = ReducedModel(M=np.atleast_2d(d["M"]), K=np.atleast_2d(d["K"]), Dm=np.atleast_2d(d["Dm"]),
                             B_force=np.atleast_2d(d["B_force"]), C_disp=np.atleast_2d(d["C_disp"]),
                             origins=np.atleast_2d(d["origins"]), axes=np.asarray(d["axes"]).reshape(-1, 3, 3),
                             units=units, info=info, sample_time=info.get("sample_time_s"), **names)
        _check_consistent(model)
        return model
    except InputError:
        raise
    except Exception as exc:  # a truncated zip, random bytes, a foreign .mat: all bad input, never a traceback
        raise InputError(f"ROM file {str(path)!r} is not a flexdesign ROM file ({_why_unreadable(exc)}; "
                         f"write one with `flexdesign rom FILE --out {path.name}`)") from None


def _check_consistent(m: ReducedModel):
    """A file edited or damaged by hand: matrices of one size, finite, names matching them."""
    n = m.M.shape[0]
    shapes = {"M": (m.M.shape, (n, n)), "K": (m.K.shape, (n, n)), "Dm": (m.Dm.shape, (n, n)),
              "B_force": (m.B_force.shape, (n, len(m.input_names))),
              "C_disp": (m.C_disp.shape, (len(m.output_names), n))}
    for name, (got, want) in shapes.items():
        if got != want:
            raise ValueError(f"{name} has shape {got}, expected {want}")
    for name in ("M", "K", "Dm", "B_force", "C_disp", "origins", "axes"):
        if not np.all(np.isfinite(getattr(m, name))):
            raise ValueError(f"{name} holds nan or inf")


def _why_unreadable(exc: Exception) -> str:
    """A short reason for a file that is not a ROM.  numpy's own message for a non-zip .npz suggests
    ``allow_pickle=True``, which would execute the file: never repeat that advice."""
    import zipfile

    if isinstance(exc, (zipfile.BadZipFile, EOFError)):
        return "truncated or not a zip archive"
    if isinstance(exc, ValueError) and "pickle" in str(exc):
        return "not an .npz archive"
    if isinstance(exc, KeyError):
        return f"no entry {exc}"
    return f"{type(exc).__name__}: {str(exc)[:120]}"


def _plain(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(type(obj).__name__)


__all__ = ["ReducedModel", "load", "asdict"]
