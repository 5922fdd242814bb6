"""The predicted machining error along the cuts of a job, and how much of the
compensation's gain survives model error (the paper's section 9, and beyond it).

- :func:`cut_errors`: per cut (a run of engaged feed moves, e.g. one slot of the stairway),
  the max and RMS of the deviation of the actual TCP path from the ideal one: in 3-D, across
  the feed in the tool plane (the wall error of a slot) and along the tool axis (the depth
  error).
- :func:`robustness_study`: the compensated program machined by N "true" robots and
  materials that differ from the model (:mod:`robomill.simulate.model_error`: stiffnesses,
  coefficients, masses, damping, flange distance, kinematics, lost motion; at one or more
  levels of that error, seeded): the residual of the compensated program and the error of
  the uncompensated one on the same true robot, re-simulated in full (voxels, forces,
  dynamics) by :func:`robomill.simulate.simulation.simulate`.

The error of a pose: actual = commanded + the true robot's deflection under the forces of
the tool where it actually cuts (:func:`machine`: the path through the ideal positions
first, then through the actual ones); error = actual - ideal. With the nominal model as the
truth, a compensated program's error is small by construction (what is left is the
change of the compliance between the ideal and the commanded pose, and the sampling of the
deflection every 0.3 mm as a mean over a revolution); the robustness study shows what model
error leaves.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robomill.cutting import CuttingCoefficients
from robomill.robot import RobotModel
from robomill.toolpath import KIND_FEED, KIND_START, ORIGIN_GOTO, Toolpath


def perturbed_coefficients(c: CuttingCoefficients, rng: np.random.Generator,
                           rel: float = 0.1) -> CuttingCoefficients:
    """Every coefficient of eq. 10 scaled by an independent U(1-rel, 1+rel)."""
    return CuttingCoefficients(*(float(v * rng.uniform(1 - rel, 1 + rel))
                                 for v in c.as_array()))


def program_toolpath(template: Toolpath, position_mm: np.ndarray, tool_axis: np.ndarray,
                     kind: np.ndarray, feed_mm_min: np.ndarray, spindle_rpm: np.ndarray,
                     line: np.ndarray) -> Toolpath:
    """A toolpath through the given poses (e.g. the compensated LIN targets), with the
    template's tool, stock and material: what the robot is commanded to do."""
    n = len(position_mm)
    kind = np.asarray(kind, dtype=np.int8).copy()
    kind[0] = KIND_START
    rpm = np.asarray(spindle_rpm, dtype=np.float64)
    return Toolpath(
        position_mm=position_mm, tool_axis=tool_axis, kind=kind,
        feed_mm_min=np.where(kind == KIND_FEED, feed_mm_min, np.nan),
        spindle_rpm=rpm, spindle_dir=np.where(rpm > 0, 1, 0).astype(np.int8),
        tool_index=np.zeros(n, np.int32), line=np.asarray(line, dtype=np.int32),
        origin=np.full(n, ORIGIN_GOTO, np.int8), tools=template.tools[:1],
        stock=template.stock, material=template.material, partno=template.partno,
        source=template.source)


AT_POINTS_ARRAYS = ("move_index", "deflection_mm")
"""What the validation's simulations return (``simulate(..., arrays=...)``): the rest of
simulation.npz's arrays are not made (on a long program they are ~1 kB a sample)."""

NOMINAL_ARRAYS = ("tcp_ideal_mm", "tool_axis", "kind", "line", "feed_mm_min", "spindle_rpm",
                  "tcp_comp_mm", "force_mean_N", "deflection_mm")
"""The compensation.npz arrays :func:`nominal_check` reads (a caller may drop the others)."""


def at_points(sim_arrays: dict, n_points: int, key: str) -> np.ndarray:
    """The samples of a simulation of a :func:`program_toolpath` at its points: the last
    sample of every move (a point ends its move)."""
    move = np.asarray(sim_arrays["move_index"]).astype(np.int64)
    last = np.full(n_points, -1, np.int64)
    last[move] = np.arange(len(move))
    if np.any(last < 0):
        missing = int(np.flatnonzero(last < 0)[0])
        raise ValueError(f"the simulation has no sample at point {missing}")
    return np.asarray(sim_arrays[key])[last]


@dataclass(frozen=True)
class CutError:
    first_line: int
    last_line: int
    length_mm: float
    max_mm: float
    rms_mm: float
    max_across_mm: float
    rms_across_mm: float
    max_depth_mm: float
    rms_depth_mm: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def cut_runs(kind: np.ndarray, force_mean_N: np.ndarray, line: np.ndarray,
             min_force_N: float = 5.0) -> list[np.ndarray]:
    """Index arrays of the cuts: runs of consecutive feed samples whose mean force exceeds
    ``min_force_N`` (the tool in the material)."""
    cutting = (np.asarray(kind) == KIND_FEED) & (np.linalg.norm(force_mean_N, axis=1) > min_force_N)
    idx = np.flatnonzero(cutting)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    return [r for r in np.split(idx, breaks) if len(r) > 1]


def cut_errors(error_mm: np.ndarray, position_mm: np.ndarray, tool_axis: np.ndarray,
               runs: list[np.ndarray], line: np.ndarray) -> list[CutError]:
    """Max and RMS of the error in each cut: |error|, its component across the feed in the
    plane normal to the tool axis, and along the tool axis."""
    out = []
    for r in runs:
        e = error_mm[r]
        p = position_mm[r]
        a = tool_axis[r] / np.linalg.norm(tool_axis[r], axis=1, keepdims=True)
        d = np.gradient(p, axis=0)
        d = d - np.sum(d * a, axis=1, keepdims=True) * a
        nd = np.linalg.norm(d, axis=1, keepdims=True)
        d = np.where(nd > 0, d / np.where(nd > 0, nd, 1.0), 0.0)
        across = np.cross(a, d)
        e_across = np.sum(e * across, axis=1)
        e_depth = np.sum(e * a, axis=1)
        mag = np.linalg.norm(e, axis=1)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()

        def rms(x):
            return float(math.sqrt(np.mean(np.square(x))))

        out.append(CutError(int(line[r[0]]), int(line[r[-1]]), float(seg), float(mag.max()),
                            rms(mag), float(np.abs(e_across).max()), rms(e_across),
                            float(np.abs(e_depth).max()), rms(e_depth)))
    return out


@dataclass(frozen=True)
class Trial:
    trial: int
    stiffness_scale_range: tuple[float, float]
    coefficient_scales: tuple[float, ...]
    uncompensated: tuple[CutError, ...]
    compensated: tuple[CutError, ...]
    level: float = 1.0      # the size of the model error (robomill.simulate.model_error)

    def to_dict(self) -> dict:
        return {"trial": self.trial, "level": self.level,
                "stiffness_scale_range": list(self.stiffness_scale_range),
                "coefficient_scales": list(self.coefficient_scales),
                "uncompensated": [c.to_dict() for c in self.uncompensated],
                "compensated": [c.to_dict() for c in self.compensated]}

    @classmethod
    def from_dict(cls, d: dict) -> Trial:
        return cls(int(d["trial"]), tuple(d["stiffness_scale_range"]),
                   tuple(d["coefficient_scales"]),
                   tuple(CutError(**c) for c in d["uncompensated"]),
                   tuple(CutError(**c) for c in d["compensated"]),
                   float(d.get("level", 1.0)))


def machine(toolpath: Toolpath, comp_arrays: dict, placement, robot: RobotModel,
            coefficients: CuttingCoefficients, options, passes: int = 2,
            first_grid: list | None = None, progress=None,
            first_deflection: np.ndarray | None = None,
            findings_out: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The errors (P, 3), workpiece frame, of the ideal and of the compensated program
    machined by ``robot`` in ``coefficients``' material, simulated in full.

    The tool cuts where it actually is, not where it is commanded. Pass 1 machines the path
    through the ideal positions (where the compensated tool is meant to be, and the
    uncompensated program's own path): deflection d_1 under those forces, actual path
    = command + d_1. Each further pass machines through the last actual path, so that the
    forces follow the engagement of the deflected tool (a fixed point; the second pass
    changes the uncompensated error by a few percent; where a cut vibrates, the compensated
    program's second pass shows the vibration that a mirrored deflection does not follow,
    whose phase the smallest change of the path moves: docs/validation.md). The
    deflection of a pass is the robot's at the poses of the path it machines, which differ
    from the commanded ones by the deflection (< 1 mm in 1.5 m of arm: a negligible change
    of the compliance). Pass 1 is shared by both programs.

    ``first_deflection``: d_1 at the points when it is already known, i.e. the deflection
    of :func:`robomill.simulate.simulation.simulate` along the ideal path with this robot,
    material and options (the compensation's ``deflection_mm``: the job's own simulation,
    which machined that path through the program's own moves); else pass 1 is simulated
    here, through the points. The two differ by the sampling: on the stairway sample by at
    most 0.005 mm of a 0.10 mm deflection (docs/validation.md).

    ``first_grid``: a list that receives pass 1's machined stock (the stock cut along the
    ideal path) when pass 1 is simulated here. ``progress``: called as ``progress(what,
    done, total)`` while each simulation runs (``what`` names the simulation, e.g. "pass
    2, uncompensated"; done and total in simulated seconds). ``findings_out``: a list that
    receives a :class:`robomill.errors.Finding` ("runaway") for each simulation whose chips
    reached the cap (its vibration runs away: the errors are then not a prediction)."""
    from .simulation import simulate
    ideal_p = np.asarray(comp_arrays["tcp_ideal_mm"], dtype=np.float64)
    axis = np.asarray(comp_arrays["tool_axis"], dtype=np.float64)
    kind = np.asarray(comp_arrays["kind"])
    line = np.asarray(comp_arrays["line"])
    feed = np.asarray(comp_arrays["feed_mm_min"], dtype=np.float64)
    rpm = np.asarray(comp_arrays["spindle_rpm"], dtype=np.float64)
    cmd_p = np.asarray(comp_arrays["tcp_comp_mm"], dtype=np.float64)
    n = len(ideal_p)

    def deflection_through(where: np.ndarray, what: str,
                           grid_out: list | None = None) -> np.ndarray:
        tp = program_toolpath(toolpath, where, axis, kind, feed, rpm, line)
        res = simulate(tp, placement, robot, material=coefficients, options=options,
                       progress=None if progress is None else
                       (lambda done, total: progress(what, done, total)),
                       arrays=AT_POINTS_ARRAYS)
        if grid_out is not None:
            grid_out.append(res.grid)
        capped = int(res.summary.get("capped_chips", 0))
        if capped and findings_out is not None:
            from robomill.errors import Finding
            findings_out.append(Finding(
                "runaway", f"the validation's simulation ({what}) runs away: {capped} chips "
                f"capped at the cutter's radius, peak force {res.summary['peak_force_N']:.0f} "
                "N; its errors are not a prediction"))
        return at_points(res.arrays, n, "deflection_mm")

    if first_deflection is not None:
        d1 = np.asarray(first_deflection, dtype=np.float64)
        if d1.shape != ideal_p.shape:
            raise ValueError(f"first_deflection has shape {d1.shape}, not {ideal_p.shape}")
    else:
        d1 = deflection_through(ideal_p, "pass 1", first_grid)
    out = []
    for cmd, name in ((ideal_p, "uncompensated"), (cmd_p, "compensated")):
        where = cmd + d1
        for k in range(2, passes + 1):
            where = cmd + deflection_through(where, f"pass {k}, {name}")
        out.append(where - ideal_p)
    return out[0], out[1]


def trial_rng(seed: int, k: int) -> np.random.Generator:
    """The random numbers of trial ``k`` of a study seeded ``seed``: its own stream, so a
    trial's robot and material do not depend on which trials ran before it or where."""
    return np.random.default_rng([int(seed), int(k)])


def robustness_trial(toolpath: Toolpath, comp_arrays: dict, placement, robot: RobotModel,
                     coefficients: CuttingCoefficients, k: int, *, seed: int = 0,
                     error=None, level: float = 1.0, options=None,
                     model_pass: bool = False) -> Trial:
    """Trial ``k`` of :func:`robustness_study`: the ideal and the compensated program
    machined on one true robot and material that differ from the model by ``error``
    (a :class:`robomill.simulate.model_error.ModelError`, its default sizes when None)
    times ``level``. ``model_pass``: ``comp_arrays["deflection_mm"]`` is the model's own
    simulation with ``options`` (see :func:`machine`'s ``first_deflection``), so a trial
    whose true robot is the model (no error) takes it as its pass 1, as
    :func:`nominal_check` does."""
    from .model_error import ModelError, model_error_trial
    return model_error_trial(toolpath, comp_arrays, placement, robot, coefficients, k,
                             seed=seed, error=ModelError() if error is None else error,
                             level=level, options=options, model_pass=model_pass)


def robustness_study(toolpath: Toolpath, comp_arrays: dict, placement, robot: RobotModel,
                     coefficients: CuttingCoefficients, *, n: int, seed: int = 0,
                     error=None, levels=(1.0,), options=None, progress=None,
                     model_pass: bool = False) -> list[Trial]:
    """Machine the ideal and the compensated program on ``n`` true robots and materials at
    each level of model error (see :mod:`robomill.simulate.model_error`), one trial after
    another in this process. ``comp_arrays``: the arrays of the nominal compensation.npz;
    ``placement``: the :class:`robomill.simulate.simulation.Placement` of the job. Trial k
    is seeded by (seed, k) and its level, so :func:`run_trial_spec` on a cluster gives the
    same trials."""
    trials = []
    total = n * len(levels)
    for level in levels:
        for k in range(n):
            trials.append(robustness_trial(toolpath, comp_arrays, placement, robot,
                                           coefficients, k, seed=seed, error=error,
                                           level=float(level), options=options,
                                           model_pass=model_pass))
            if progress is not None:
                progress(len(trials), total)
    return trials


# ---- the same trial as a task for a worker: plain data in, plain data out --------------

_JOBS: dict = {}        # inputs of the last jobs a worker ran, by their content
_SCRATCH: list = []     # this process's scratch folder for inputs sent as bytes


def _materialise(blob: bytes, suffix: str) -> str:
    """A file of ``blob`` in this process's scratch folder (once per content)."""
    import hashlib
    import tempfile
    if not _SCRATCH:
        _SCRATCH.append(tempfile.mkdtemp(prefix="robomill-worker-"))
    path = Path(_SCRATCH[0]) / (hashlib.sha256(blob).hexdigest()[:32] + suffix)
    if not path.exists():  # atomic: a failed write leaves no truncated input to reuse
        from robomill.artefacts import atomic_write_bytes
        atomic_write_bytes(path, blob)
    return str(path)


def _file(spec: dict, key: str, suffix: str) -> str | None:
    """The file of input ``key``: its path where this worker sees the same content (a local
    cluster, a shared file system), else its bytes written to the scratch folder."""
    import hashlib
    blob = spec.get(key)
    if blob is None:
        return None
    path = spec.get(f"{key}_path")
    if path and Path(path).is_file():
        data = Path(path).read_bytes()
        if hashlib.sha256(data).digest() == hashlib.sha256(blob).digest():
            return path
    return _materialise(blob, suffix)


def trial_specs(apt_path, compensation_path, robot_path, *, tool_length_mm, material,
                placement, options, n: int, seed: int, error=None,
                levels=(1.0,), model_pass: bool = False) -> tuple[dict, list[dict]]:
    """The tasks of an n-trial study at each level for :func:`run_trial_spec`: (the inputs
    every trial shares: the files' bytes, to send once; one small dict per trial, with the
    paths, the job's parameters, a digest of all inputs that keys a worker's cache, its
    level and its index)."""
    from .model_error import ModelError
    import hashlib

    from robomill.artefacts import read_input_bytes

    def resolved(path):
        return None if path is None else str(Path(path).resolve())

    shared = {"apt": read_input_bytes(apt_path),
              "compensation": read_input_bytes(compensation_path),
              "robot": None if robot_path is None else read_input_bytes(robot_path)}
    base = {"apt_path": resolved(apt_path), "compensation_path": resolved(compensation_path),
            "robot_path": resolved(robot_path), "tool_length_mm": tool_length_mm,
            "material": material, "placement": placement_spec(placement),
            "options": options.to_dict(), "seed": int(seed),
            "error": (ModelError() if error is None else error).to_dict(),
            "model_pass": bool(model_pass)}
    h = hashlib.sha256()
    for k in ("apt", "compensation", "robot"):
        h.update(hashlib.sha256(shared[k] or b"").digest())
    h.update(repr((tool_length_mm, material, sorted(base["placement"].items()))).encode())
    base["inputs_key"] = h.hexdigest()
    return shared, [{**base, "level": float(level), "k": k} for level in levels
                    for k in range(n)]


def _job_inputs(spec: dict):
    """The job's toolpath, compensation arrays, placement, robot and coefficients, loaded
    once per worker process for the same inputs (``spec["inputs_key"]``)."""
    key = spec["inputs_key"]
    if key not in _JOBS:
        from robomill.apt import read_apt
        from robomill.artefacts import read_npz
        from robomill.process import coefficients_for
        from robomill.robot import build_robot

        from .simulation import Placement
        tp = read_apt(_file(spec, "apt", ".apt"))
        comp = read_npz(_file(spec, "compensation", ".npz"), "compensation", 1).arrays
        robot = build_robot(_file(spec, "robot", ".toml"), spec.get("tool_length_mm"))
        pl = spec["placement"]
        placement = Placement(
            world_T_workpiece=np.asarray(pl["world_T_workpiece"], dtype=np.float64),
            tool_rotation_deg=float(pl.get("tool_rotation_deg", 0.0)),
            world_T_base=(None if pl.get("world_T_base") is None
                          else np.asarray(pl["world_T_base"], dtype=np.float64)),
            status=pl.get("status"),
            first_axes_deg=(None if pl.get("first_axes_deg") is None
                            else tuple(pl["first_axes_deg"])))
        coeffs = coefficients_for(tp, spec.get("material"))
        if len(_JOBS) >= 4:
            _JOBS.clear()
        _JOBS[key] = (tp, comp, placement, robot, coeffs)
    return _JOBS[key]


def placement_spec(placement) -> dict:
    """A :class:`robomill.simulate.simulation.Placement` as plain data for a task."""
    def arr(a):
        return None if a is None else np.asarray(a, dtype=np.float64).tolist()
    return {"world_T_workpiece": arr(placement.world_T_workpiece),
            "tool_rotation_deg": float(placement.tool_rotation_deg),
            "world_T_base": arr(placement.world_T_base),
            "status": None if placement.status is None else int(placement.status),
            "first_axes_deg": (None if placement.first_axes_deg is None
                               else [float(a) for a in placement.first_axes_deg])}


def run_trial_spec(spec: dict) -> dict:
    """One robustness trial from plain data (what a Dask worker is sent): a task of
    :func:`trial_specs` merged with its shared inputs (the bytes of the APT file, of
    compensation.npz and of the robot file, None: the packaged one). Returns
    :meth:`Trial.to_dict`."""
    from .model_error import ModelError
    from .simulation import SimulationOptions
    tp, comp, placement, robot, coeffs = _job_inputs(spec)
    opts = SimulationOptions(**spec.get("options", {}))
    return robustness_trial(tp, comp, placement, robot, coeffs, int(spec["k"]),
                            seed=int(spec["seed"]), error=ModelError(**spec["error"]),
                            level=float(spec.get("level", 1.0)), options=opts,
                            model_pass=bool(spec.get("model_pass", False))).to_dict()


@dataclass(frozen=True)
class WallError:
    """Deviation of the machined surfaces of one cut, actual against ideal path, read off
    the voxel model (quantised to the voxel edge): the walls on both sides of the feed at
    ``height_mm`` above the floor (positive: cut too far, outwards), and the floor along
    the tool axis (positive: cut too deep)."""

    first_line: int
    probes: int
    max_left_mm: float
    rms_left_mm: float
    max_right_mm: float
    rms_right_mm: float
    max_floor_mm: float
    rms_floor_mm: float
    voxel_mm: float
    height_mm: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _boundary(grid, start: np.ndarray, direction: np.ndarray, span_mm: float,
              step_mm: float) -> np.ndarray:
    """Distance along ``direction`` from ``start`` (N, 3) to the first material voxel, or
    NaN within ``span_mm``."""
    t = np.arange(0.0, span_mm + 1e-9, step_mm)
    pts = start[:, None, :] + t[None, :, None] * direction[:, None, :]
    mat = grid.is_material(pts.reshape(-1, 3)).reshape(len(start), len(t))
    first = np.argmax(mat, axis=1)
    out = t[first].astype(np.float64)
    out[~mat.any(axis=1)] = np.nan
    return out


def cut_stock(grid, toolpath: Toolpath, shape, progress=None,
              piece_steps: int | None = None, whole_translations: bool = True) -> None:
    """Machine ``toolpath`` (one tool, ``shape``) out of ``grid``: the volume steps of
    :func:`robomill.stock.machine_toolpath` and its sweep removal
    (:func:`robomill.process.remove_steps`), without the engagement maps that
    machine_toolpath also computes (the walls only need the stock: the same voxels,
    tested). The steps are planned for one piece of moves at a time
    (:func:`robomill.simulate.simulation.move_pieces`, ``piece_steps`` volume steps about,
    default the simulation's): each move is planned alone, so these are the whole
    program's steps in its order, and the plan (~300 B a volume step) is held for one piece
    only. ``progress(done, total)`` in moves (done fractional within a piece)."""
    from robomill.process import remove_steps
    from robomill.stock import EngagementConfig, plan_steps
    from .simulation import PIECE_STEPS, move_pieces, piece_program
    cfg = EngagementConfig()
    step = cfg.step_mm(grid.voxel_mm)
    n = len(toolpath)
    pieces = move_pieces(toolpath, step, shape.flute_length_mm,
                         PIECE_STEPS if piece_steps is None else piece_steps)
    for a, b in pieces:
        steps = plan_steps(piece_program(toolpath, a, b), step, [shape.flute_length_mm],
                           cfg.rapid_mm_min, whole_translations=whole_translations)
        remove_steps(grid, shape, steps, None if progress is None else
                     (lambda d, m, a=a, b=b: progress(a - 1 + (b - a) * d / max(m, 1),
                                                      max(n - 1, 1))))


def machined_stock(toolpath: Toolpath, position_mm: np.ndarray, axis: np.ndarray,
                   kind: np.ndarray, line: np.ndarray, voxel_mm: float, progress=None):
    """The job's stock (``voxel_mm`` voxels) machined along the points ``position_mm`` with
    the tool axes ``axis`` (:func:`cut_stock`; the feed and speed do not matter to the
    removal). ``progress(done, total)`` in volume steps."""
    from robomill.process import resolve_cutters, stock_grid
    n = len(position_mm)
    g = stock_grid(toolpath, voxel_mm)
    cut_stock(g, program_toolpath(toolpath, np.asarray(position_mm, dtype=np.float64), axis,
                                  kind, np.where(np.asarray(kind) == KIND_FEED, 1000.0, np.nan),
                                  np.full(n, 1000.0), line),
              resolve_cutters(toolpath).shapes[0], progress)
    return g


def wall_errors(toolpath: Toolpath, ideal_p: np.ndarray, axis: np.ndarray,
                actual_p: np.ndarray, kind: np.ndarray, line: np.ndarray,
                runs: list[np.ndarray], *, voxel_mm: float = 0.1, spacing_mm: float = 1.0,
                height_mm: float = 0.5, ideal_grid=None, progress=None) -> list[WallError]:
    """Machine the stock twice, along the ideal and along the actual tool path (both with
    the ideal tool axes), and compare the walls and floors of each cut (see WallError).
    ``ideal_grid``: the stock already machined along the ideal path (e.g. the first pass of
    :func:`machine`, which plans the same volume steps on the same grid), only read.
    ``progress(what, done, total)``: called while the stock is machined (volume steps)."""
    from robomill.process import resolve_cutters
    shape = resolve_cutters(toolpath).shapes[0]
    grids = [] if ideal_grid is None else [ideal_grid]
    todo = (ideal_p, actual_p) if ideal_grid is None else (actual_p,)
    for i, p in enumerate(todo):
        grids.append(machined_stock(toolpath, p, axis, kind, line, voxel_mm,
                                    None if progress is None else
                                    (lambda d, n, what=f"walls, stock {i + 1} of {len(todo)}":
                                     progress(what, d, n))))
    R = shape.radius_mm
    out = []
    for r in runs:
        p, a = ideal_p[r], axis[r] / np.linalg.norm(axis[r], axis=1, keepdims=True)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        keep = np.unique(np.searchsorted(s, np.arange(0.0, s[-1] + 1e-9, spacing_mm)))
        keep = keep[(keep > 0) & (keep < len(r) - 1)]
        d = np.gradient(p, axis=0)[keep]
        aa = a[keep]
        d = d - np.sum(d * aa, axis=1, keepdims=True) * aa
        nd = np.linalg.norm(d, axis=1)
        across = nd > 1e-9  # a probe needs a feed across the tool axis (not a plunge)
        keep, d, aa = keep[across], d[across] / nd[across, None], aa[across]
        if len(keep) == 0:  # no wall to read: the cut keeps its row (NaN), in order
            out.append(WallError(int(line[r[0]]), 0, *([math.nan] * 6), float(voxel_mm),
                                 float(height_mm)))
            continue
        pa = p[keep]
        c = np.cross(aa, d)  # left of the feed
        res = {}
        for name, side in (("left", c), ("right", -c)):
            start = pa + height_mm * aa + (R - 2.0) * side
            wi = _boundary(grids[0], start, side, 4.0, 0.25 * voxel_mm)
            wa = _boundary(grids[1], start, side, 4.0, 0.25 * voxel_mm)
            res[name] = wa - wi  # material farther out: the wall was cut too far
        fi = _boundary(grids[0], pa + 1.0 * aa, -aa, 2.0, 0.25 * voxel_mm)
        fa = _boundary(grids[1], pa + 1.0 * aa, -aa, 2.0, 0.25 * voxel_mm)
        res["floor"] = fa - fi

        def stats(x):
            x = x[np.isfinite(x)]
            if len(x) == 0:
                return math.nan, math.nan
            return float(np.max(np.abs(x))), float(math.sqrt(np.mean(x * x)))

        (ml, rl), (mr, rr), (mf, rf) = stats(res["left"]), stats(res["right"]), stats(res["floor"])
        out.append(WallError(int(line[r[0]]), int(len(keep)), ml, rl, mr, rr, mf, rf,
                             float(voxel_mm), float(height_mm)))
    return out


def _same_grid(grid, toolpath: Toolpath, voxel_mm: float) -> bool:
    """Whether ``grid`` (pass 1's stock) has the voxels and extent that wall_errors' own
    stock would have: only then is it the same machining."""
    from robomill.process import stock_grid
    fresh = stock_grid(toolpath, voxel_mm)
    return (grid.voxel_mm == fresh.voxel_mm and tuple(grid.dims) == tuple(fresh.dims)
            and np.array_equal(grid.origin_mm, fresh.origin_mm))


def nominal_check(toolpath: Toolpath, comp_arrays: dict, placement, robot: RobotModel,
                  coefficients: CuttingCoefficients, options=None, walls: bool = True,
                  progress=None, model_pass: bool = False, findings_out: list | None = None
                  ) -> tuple[Trial, list[WallError], list[WallError]]:
    """The ideal and the compensated program machined on the nominal robot and material
    (:func:`machine`): the predicted machining error without and with compensation when
    the model is right. With ``walls``, also the machined walls and floors of each cut read
    off the voxel model (:func:`wall_errors`). ``progress(what, done, total)``: see
    :func:`machine` and :func:`wall_errors` (``what`` names the program for the walls).
    ``model_pass``: ``comp_arrays["deflection_mm"]`` is the deflection of the job's own
    simulation with this robot, material and ``options`` (true of a compensation made from
    it); it is then pass 1 (:func:`machine`'s ``first_deflection``) instead of simulating
    the ideal path again. ``findings_out``: see :func:`machine`."""
    from .simulation import SimulationOptions
    opts = options if options is not None else SimulationOptions()
    ideal_p = np.asarray(comp_arrays["tcp_ideal_mm"], dtype=np.float64)
    axis = np.asarray(comp_arrays["tool_axis"], dtype=np.float64)
    line = np.asarray(comp_arrays["line"])
    runs = cut_runs(comp_arrays["kind"], np.asarray(comp_arrays["force_mean_N"]), line)
    first: list = []
    e_unc, e_com = machine(toolpath, comp_arrays, placement, robot, coefficients, opts,
                           first_grid=first, progress=progress,
                           first_deflection=comp_arrays["deflection_mm"] if model_pass
                           else None, findings_out=findings_out)
    unc = cut_errors(e_unc, ideal_p, axis, runs, line)
    com = cut_errors(e_com, ideal_p, axis, runs, line)
    w_unc: list[WallError] = []
    w_com: list[WallError] = []
    if walls:
        kind = np.asarray(comp_arrays["kind"])
        # the stock along the ideal path: a pass 1 simulated by machine() cut it already
        # (the same program, grid and volume steps); else it is machined here, once for
        # both programs
        ideal_grid = first[0] if first and _same_grid(first[0], toolpath, opts.voxel_mm) \
            else None
        if ideal_grid is None:
            ideal_grid = machined_stock(toolpath, ideal_p, axis, kind, line, opts.voxel_mm,
                                        None if progress is None else
                                        (lambda d, n: progress("walls, the ideal stock", d, n)))
        def named(program):
            if progress is None:
                return None
            return lambda what, done, total: progress(f"{what} ({program})", done, total)

        w_unc = wall_errors(toolpath, ideal_p, axis, ideal_p + e_unc, kind, line, runs,
                            voxel_mm=opts.voxel_mm, ideal_grid=ideal_grid,
                            progress=named("uncompensated"))
        w_com = wall_errors(toolpath, ideal_p, axis, ideal_p + e_com, kind, line, runs,
                            voxel_mm=opts.voxel_mm, ideal_grid=ideal_grid,
                            progress=named("compensated"))
    return Trial(-1, (1.0, 1.0), (1.0,) * 6, tuple(unc), tuple(com)), w_unc, w_com


WORSE_MARGIN_MM = 0.005  # two simulations of one path differ by up to this (docs/validation.md)


def worse_cuts(trial: Trial, margin_mm: float | None = None) -> list:
    """The cuts whose compensated max error exceeds the uncompensated one by more than
    ``margin_mm`` (default :data:`WORSE_MARGIN_MM`, the validation's own sampling noise), as
    :class:`robomill.errors.Finding` ("compensation-worse", at the cut's first line): where
    the mirrored deflection makes the part worse than no compensation, e.g. a cut whose
    deflection is mostly vibration."""
    from robomill.errors import Finding
    margin = WORSE_MARGIN_MM if margin_mm is None else float(margin_mm)
    out = []
    for i, (u, c) in enumerate(zip(trial.uncompensated, trial.compensated)):
        if c.max_mm > u.max_mm + margin:
            out.append(Finding(
                "compensation-worse",
                f"cut {i + 1} (lines {u.first_line}-{u.last_line}): max error "
                f"{c.max_mm:.4f} mm with compensation, {u.max_mm:.4f} mm without "
                "(nominal validation)", u.first_line))
    return out


def summarise(trials: list[Trial]) -> dict:
    """Distribution over the trials of each cut's max error, uncompensated and
    compensated, and the share of the error the compensation removes."""
    if not trials:
        return {}
    n_cuts = len(trials[0].compensated)
    out = []
    for c in range(n_cuts):
        u = np.array([t.uncompensated[c].max_mm for t in trials])
        v = np.array([t.compensated[c].max_mm for t in trials])
        gain = 1.0 - v / np.where(u > 0, u, np.nan)
        out.append({"cut": c + 1, "first_line": trials[0].compensated[c].first_line,
                    "uncompensated_max_mm": {"min": float(u.min()), "median": float(np.median(u)),
                                             "max": float(u.max())},
                    "compensated_max_mm": {"min": float(v.min()), "median": float(np.median(v)),
                                           "max": float(v.max())},
                    "gain_percent": {"min": float(100 * np.nanmin(gain)),
                                     "median": float(100 * np.nanmedian(gain)),
                                     "max": float(100 * np.nanmax(gain))}})
    return {"trials": len(trials), "cuts": out}
