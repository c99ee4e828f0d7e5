"""CalculiX (ccx) input decks on flexdesign's mesh, and its results read back.

Used to verify flexdesign against an independent solver on the *same* mesh, and to hand models to
users who run CalculiX.  Node order: flexdesign's VTK order is CalculiX's C3D10 / C3D20 order.
Supported: Dirichlet fixes (zero or prescribed), rigid couplings (``*RIGID BODY``), reference loads,
``*FREQUENCY`` and ``*STATIC`` steps.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

CCX_TYPE = {"tet10": "C3D10", "tet4": "C3D4", "hex20": "C3D20R"}  # integration as flexdesign's


def ccx_executable() -> str | None:
    return shutil.which("ccx")


def _write_set(f, keyword, name, ids):
    f.write(f"*{keyword}SET, {keyword}SET={name}\n")
    ids = np.asarray(ids) + 1
    for i in range(0, len(ids), 16):
        f.write(", ".join(str(v) for v in ids[i:i + 16]) + "\n")


def write_mesh(path, mesh, regions: dict, material=None):
    """A mesh deck (``.inp``): nodes, elements, an NSET per named region and an ELSET per volume region; with
    ``material`` also its *MATERIAL and *SOLID SECTION.  Read back by ``kind = "mesh"`` (sets -> regions)."""
    path = Path(path)
    with path.open("w") as f:
        f.write("*HEADING\nflexdesign mesh export (coordinates in m)\n*NODE, NSET=NALL\n")
        for i, p in enumerate(mesh.points):
            f.write(f"{i + 1}, {p[0]:.12e}, {p[1]:.12e}, {p[2]:.12e}\n")
        _write_elements(f, mesh)
        for name, region in regions.items():
            safe = re.sub(r"[^A-Za-z0-9_]", "_", name)
            if len(region.nodes):
                _write_set(f, "N", safe, region.nodes)
            if region.elements is not None and len(region.elements):
                _write_set(f, "EL", safe, region.elements)
        if material is not None:
            f.write(f"*MATERIAL, NAME=MAT\n*ELASTIC\n{material.youngs_modulus:.12e}, {material.poisson_ratio:.12e}\n"
                    f"*DENSITY\n{material.density:.12e}\n*SOLID SECTION, ELSET=EALL, MATERIAL=MAT\n")


def _write_elements(f, mesh):
    f.write(f"*ELEMENT, TYPE={CCX_TYPE[mesh.element_type]}, ELSET=EALL\n")
    for i, e in enumerate(mesh.elements):
        ids = [str(i + 1)] + [str(v + 1) for v in e]
        # ccx reads at most 16 entries a line; a trailing comma continues the element
        f.write(",\n".join(", ".join(ids[k:k + 16]) for k in range(0, len(ids), 16)) + "\n")


def write_deck(path, problem, n_modes: int = 0, static: bool = False, nlgeom_steps: int = 0,
               tolerance: float | None = None, temperature=None):
    """Write an .inp deck of ``problem`` (a :class:`flexdesign.fe.problem.Problem`): a modal step, a linear
    static step, or with ``nlgeom_steps`` a geometrically nonlinear static step (``*STEP, NLGEOM``) in that many
    fixed, equal increments, the loads and prescribed values ramped, every increment's displacements printed.
    ``tolerance``: ccx's residual and correction criteria (``*CONTROLS, PARAMETERS=FIELD``; defaults 0.005 and
    0.01, loose for a parasitic motion a thousandth of the stroke), with room for the iterations it then needs.
    ``temperature``: a :class:`~flexdesign.fe.thermal.Temperature` the static step applies at every node
    (``*EXPANSION`` from zero, ``*INITIAL CONDITIONS`` 0, ``*TEMPERATURE``), beside the loads."""
    mesh = problem.mesh
    mat = problem.material
    path = Path(path)
    with path.open("w") as f:
        f.write("*HEADING\nflexdesign export\n*NODE, NSET=NALL\n")
        for i, p in enumerate(mesh.points):
            f.write(f"{i + 1}, {p[0]:.12e}, {p[1]:.12e}, {p[2]:.12e}\n")
        ref_nodes = {}
        next_node = mesh.n_nodes + 1
        for ref in problem.references:
            ref_nodes[ref.name] = (next_node, next_node + 1)  # reference node, rotation node
            for k in range(2):
                f.write(f"{next_node + k}, {ref.position[0]:.12e}, {ref.position[1]:.12e}, {ref.position[2]:.12e}\n")
            next_node += 2
        _write_elements(f, mesh)
        f.write(f"*MATERIAL, NAME=MAT\n*ELASTIC\n{mat.youngs_modulus:.12e}, {mat.poisson_ratio:.12e}\n"
                f"*DENSITY\n{mat.density:.12e}\n")
        if temperature is not None:
            f.write(f"*EXPANSION, ZERO=0.\n{mat.thermal_expansion:.12e}\n")
        f.write("*SOLID SECTION, ELSET=EALL, MATERIAL=MAT\n")
        if temperature is not None:
            f.write("*INITIAL CONDITIONS, TYPE=TEMPERATURE\nNALL, 0.\n")
        for ref in problem.references:
            if ref.coupling != "rigid":
                raise ValueError(f"CalculiX export: reference {ref.name!r} is averaging; only rigid couplings export")
            rd = ref.dofs(problem.dofmap.n_node_dofs)
            held = bool(np.all(problem.dofmap.prescribed[rd]) and not np.any(problem.dofmap.g[rd]))
            if ref.axes is not None and not np.allclose(ref.axes, np.eye(3)) and not held:  # held: any frame
                raise ValueError(f"CalculiX export: reference {ref.name!r} has local axes; only global ones export")
            _write_set(f, "N", f"R_{ref.name}", ref.nodes)
            rn, rot = ref_nodes[ref.name]
            f.write(f"*RIGID BODY, NSET=R_{ref.name}, REF NODE={rn}, ROT NODE={rot}\n")
        # Dirichlet conditions, then loads: node DOFs, and reference DOFs (translations on REF NODE,
        # rotations on ROT NODE)
        f.write("*BOUNDARY\n")
        for node, dof, value in _entries(problem, ref_nodes, problem.dofmap.prescribed, problem.dofmap.g):
            f.write(f"{node}, {dof}, {dof}, {value:.12e}\n")
        if n_modes:
            f.write(f"*STEP\n*FREQUENCY\n{n_modes}\n*NODE FILE\nU\n*END STEP\n")
        if static or nlgeom_steps:
            _static_step(f, problem, ref_nodes, nlgeom_steps, tolerance, temperature)
    return ref_nodes


def _static_step(f, problem, ref_nodes, nlgeom_steps: int, tolerance, temperature):
    """A linear (or NLGEOM, in equal increments) static step: the loads, the temperatures, node output."""
    if nlgeom_steps:
        dt = 1.0 / nlgeom_steps
        f.write(f"*STEP, NLGEOM, INC={10 * nlgeom_steps}\n")
        if tolerance is not None:
            f.write(f"*CONTROLS, PARAMETERS=FIELD\n{tolerance:.3e}, {tolerance:.3e}\n"
                    "*CONTROLS, PARAMETERS=TIME INCREMENTATION\n50, 50, 9, 100, 10, 4, 0, 5\n")
        f.write(f"*STATIC, DIRECT\n{dt:.12e}, 1.0\n*CLOAD\n")
    else:
        f.write("*STEP\n*STATIC\n*CLOAD\n")
    for node, dof, value in _entries(problem, ref_nodes, problem.f != 0, problem.f):
        f.write(f"{node}, {dof}, {value:.12e}\n")
    if temperature is not None:
        f.write("*TEMPERATURE\n")
        for i, value in enumerate(temperature.at(problem.mesh.points)):
            f.write(f"{i + 1}, {value:.12e}\n")
    f.write("*NODE PRINT, NSET=NALL\nU\n*END STEP\n")


def _entries(problem, ref_nodes, mask, values):
    """(ccx node, ccx DOF 1-3, value) for the full DOFs selected by ``mask``."""
    nd = problem.dofmap.n_node_dofs
    for dof in np.flatnonzero(mask[:nd]):
        node, comp = divmod(int(dof), 3)
        yield node + 1, comp + 1, float(values[dof])
    for ref in problem.references:
        rd = ref.dofs(nd)
        rn, rot = ref_nodes[ref.name]
        for d in range(6):
            if mask[rd[d]]:
                yield (rn if d < 3 else rot), d % 3 + 1, float(values[rd[d]])


def run(deck: Path, threads: int = 1, timeout: float = 3600) -> dict:
    """Run ccx on ``deck`` (path without or with .inp); returns wall time and peak memory (kB)."""
    deck = Path(deck)
    job = deck.with_suffix("")
    env = {"OMP_NUM_THREADS": str(threads), "CCX_NPROC_EQUATION_SOLVER": str(threads), "PATH": "/usr/bin:/bin"}
    time_cmd = shutil.which("time") or "/usr/bin/time"
    t0 = time.perf_counter()
    cmd = [ccx_executable(), "-i", job.name]
    use_time = Path(time_cmd).exists()
    if use_time:
        cmd = [time_cmd, "-f", "PEAKRSS %M"] + cmd
    proc = subprocess.run(cmd, cwd=job.parent, capture_output=True, text=True, timeout=timeout, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode != 0 or "ERROR" in proc.stdout:
        raise RuntimeError(f"ccx failed: {proc.stdout[-2000:]} {proc.stderr[-2000:]}")
    peak = None
    m = re.search(r"PEAKRSS (\d+)", proc.stderr)
    if m:
        peak = int(m.group(1))
    return {"wall_s": wall, "peak_rss_kb": peak, "stdout": proc.stdout}


def read_frequencies(dat_path) -> np.ndarray:
    """Frequencies (Hz) from the EIGENVALUE OUTPUT table of a .dat file."""
    text = Path(dat_path).read_text()
    block = text.split("E I G E N V A L U E   O U T P U T")[1]
    freqs = []
    for line in block.splitlines():
        parts = line.split()
        if len(parts) == 5 and parts[0].isdigit():
            freqs.append(float(parts[3]))  # MODE, EIGENVALUE, real rad/time, real cycles/time, imag
        elif len(parts) == 4 and parts[0].isdigit():
            freqs.append(float(parts[3]))
        elif freqs and not parts:
            break
    return np.array(freqs)


def read_node_displacements(dat_path, n_nodes: int) -> np.ndarray:
    """Nodal displacements (n_nodes, 3) from the last *NODE PRINT U block of a .dat file."""
    return read_displacement_history(dat_path, n_nodes)[-1][1]


def read_displacement_history(dat_path, n_nodes: int) -> list[tuple[float, np.ndarray]]:
    """(step time, nodal displacements (n_nodes, 3)) of every *NODE PRINT U block of a .dat file, in order."""
    out = []
    for block in Path(dat_path).read_text().split("displacements (vx,vy,vz)")[1:]:
        lines = block.splitlines()
        time_value = float(lines[0].split("time")[-1])
        u = np.zeros((n_nodes, 3))
        for line in lines[1:]:
            parts = line.split()
            if len(parts) == 4:
                node = int(parts[0]) - 1
                if node < n_nodes:
                    u[node] = [float(v) for v in parts[1:]]
            elif parts:
                break
        out.append((time_value, u))
    if not out:
        raise ValueError(f"{dat_path}: no displacement block (*NODE PRINT U) in CalculiX's output")
    return out
