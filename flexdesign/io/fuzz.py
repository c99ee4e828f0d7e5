"""Hostile variants of the files flexdesign reads, and a runner that sorts what the CLI does with them.

A TOML variant changes one to three keys of a shipped file: a negative, zero, huge (1e30) or tiny (1e-30) value,
a wrong unit, a bare unit (``"mm"``), garbage text, a wrong type, a missing key or an unknown one.  Each file type
runs through the verb that reads it (:data:`COMMANDS`): a description through ``mesh``, a study through
``study --check`` (every key, path, expression and the point list, nothing computed), a simulation through
``simulate``.  A ROM variant damages a ROM file (truncated, random bytes, flipped bytes, an array made nan,
a matrix of the wrong shape, an entry missing) and reads it as a simulation's plant; an FMU variant runs
``rom --out part.fmu`` with a hostile option (modes, cutoff, damping, sample time).  Each runs in a child
process under a time limit; its outcome is one of

* ``error``   - exit code 2 and a single stderr line naming the changed key (or its table);
* ``ok``      - a mesh was written (a variant inside the kind's envelope);
* ``traceback``, ``unclear`` (an error that does not name the key), ``hang`` (over the time limit), ``memory``
  (peak RSS over the limit), ``silent`` (a finished simulation whose metrics hold a nan or an empty figure
  that no claim or message explains), ``noisy`` (a library's warning on stderr) - what must never happen.

Used by ``tests/test_hostile_input.py`` (a seeded handful) and ``benchmarks/fuzz.py`` (a thousand).
"""

from __future__ import annotations

import copy
import json
import os
import random
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

BAD_VALUES = [
    ("negative", lambda v: _scaled(v, -1.0)), ("zero", lambda v: _scaled(v, 0.0)),
    ("huge", lambda v: _replace_number(v, "1e30")), ("tiny", lambda v: _replace_number(v, "1e-30")),
    ("large", lambda v: _scaled(v, 1e4)), ("small", lambda v: _scaled(v, 1e-4)),
    ("wrong unit", lambda v: _unit(v, "kg")), ("bare unit", lambda v: "mm"), ("garbage", lambda v: "twelve"),
    ("wrong type", lambda v: [v, v]), ("bare huge number", lambda v: 10**18), ("nan", lambda v: "nan mm"),
]


PEAK_TAG = "FLEXDESIGN_CHILD_PEAK_KB"


@dataclass
class Outcome:
    variant: str
    what: str  # the change, e.g. "thickness: huge"
    status: str  # error | ok | traceback | unclear | hang | memory | silent | noisy
    seconds: float
    peak_gb: float
    message: str


def _number_and_unit(v):
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v), ""
    if isinstance(v, str):
        parts = v.split(maxsplit=1)
        try:
            return float(parts[0]), (parts[1] if len(parts) > 1 else "")
        except ValueError:
            return None, v
    return None, ""


def _scaled(v, factor):
    x, unit = _number_and_unit(v)
    if x is None:
        return v
    return f"{x * factor:g} {unit}".strip() if unit else x * factor


def _replace_number(v, text):
    _, unit = _number_and_unit(v)
    return f"{text} {unit}".strip() if unit else float(text)


def _unit(v, unit):
    x, _ = _number_and_unit(v)
    return f"{x if x is not None else 1:g} {unit}"


def _leaves(data: dict, prefix=()):
    """(path, value) of every scalar key (sub-tables walked, arrays of tables left out)."""
    for k, v in data.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + (k,))
        elif not (isinstance(v, list) and v and isinstance(v[0], dict)):
            yield prefix + (k,), v


def variants(files: list[Path], n: int, seed: int) -> list[tuple[str, dict, str]]:
    """``n`` (name, file dict, what changed) variants of the TOML ``files``."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        path = files[i % len(files)]
        data = tomllib.loads(path.read_text())
        leaves = [p for p, _ in _leaves(data) if p[-1] not in ("kind", "material", "description", "name")]
        changes = []
        for _ in range(rng.choice((1, 1, 1, 2, 3))):
            key = rng.choice(leaves)
            table = data
            for part in key[:-1]:
                table = table[part]
            kind = rng.random()
            if kind < 0.1:
                table.pop(key[-1], None)
                changes.append(f"{'.'.join(key)}: missing")
            elif kind < 0.18:
                table[key[-1] + "_typo"] = table.get(key[-1], 1)
                changes.append(f"{'.'.join(key)}_typo: unknown")
            elif key[-1] in table:
                label, bad = rng.choice(BAD_VALUES)
                table[key[-1]] = bad(copy.deepcopy(table[key[-1]]))
                changes.append(f"{'.'.join(key)}: {label}")
        out.append((f"{path.stem}_{i:04d}", data, "; ".join(changes)))
    return out


def toml_text(data: dict) -> str:
    """A description dict as TOML (scalars and lists of scalars, nested tables, arrays of tables)."""
    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v) if not isinstance(v, float) or v == v and abs(v) != float("inf") else '"nan"'
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        return json.dumps(str(v))

    def table(d, prefix):
        lines = [f"{k} = {scalar(v)}" for k, v in d.items()
                 if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
        for k, v in d.items():
            if isinstance(v, dict):
                lines += ["", f"[{prefix}{k}]"] + table(v, f"{prefix}{k}.")
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for item in v:
                    lines += ["", f"[[{prefix}{k}]]"] + table(item, f"{prefix}{k}.")
        return lines

    return "\n".join(table(data, "")) + "\n"


# file type -> the verb's arguments after the variant's path (the output named after the variant)
COMMANDS = {"description": lambda out: ["mesh", "{path}", "--out", f"{out}.vtu"],
            "study": lambda out: ["study", "{path}", "--check"],
            "simulation": lambda out: ["simulate", "{path}", "--out", out, "-q"]}


def file_type(path: Path) -> str:
    """Which verb reads a shipped TOML file: by the table that only that type has."""
    data = tomllib.loads(Path(path).read_text())
    if "plant" in data:
        return "simulation"
    if any(k in data for k in ("parameters", "designs", "optimize", "outputs")):
        return "study"
    return "description"


ROM_DAMAGES = ("truncated", "random bytes", "flipped bytes", "nan entry", "wrong shape", "missing entry", "empty")


def rom_variants(rom: Path, n: int, seed: int, folder: Path) -> list[tuple[str, dict, str]]:
    """``n`` damaged copies of a ROM file (.npz) in ``folder``, each the plant of a simulation variant."""
    import numpy as np

    rng = random.Random(seed)
    folder.mkdir(parents=True, exist_ok=True)
    raw = Path(rom).read_bytes()
    with np.load(rom, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    out = []
    for i in range(n):
        damage = ROM_DAMAGES[i % len(ROM_DAMAGES)]
        path = folder / f"rom_{i:04d}.npz"
        path.write_bytes(_damaged(raw, arrays, damage, rng))
        simulation = {"plant": str(path), "duration": "0.01 s",
                      "trajectory": {"type": "step", "target": ["1 um", "0 urad", "0 urad"]}}
        out.append((f"rom_{i:04d}", simulation, f"plant: {damage}"))
    return out


def _damaged(raw: bytes, arrays: dict, damage: str, rng) -> bytes:
    """A ROM file's bytes after one of :data:`ROM_DAMAGES`."""
    import io

    import numpy as np

    if damage == "truncated":
        return raw[:rng.randrange(1, len(raw))]
    if damage == "random bytes":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 4096)))
    if damage == "flipped bytes":
        b = bytearray(raw)
        for _ in range(rng.randrange(1, 8)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if damage == "empty":
        return b""
    changed = dict(arrays)
    name = rng.choice([k for k in ("M", "K", "Dm", "B_force", "C_disp") if k in changed])
    if damage == "nan entry":
        a = changed[name].astype(float).copy()
        a.flat[rng.randrange(a.size)] = float("nan")
        changed[name] = a
    elif damage == "wrong shape":
        changed[name] = changed[name][:-1]
    else:
        changed.pop(name)
    buffer = io.BytesIO()
    np.savez(buffer, **changed)
    return buffer.getvalue()


FMU_OPTIONS = (("--modes", ("-1", "0", "401", "1e9", "four", "2.5")),
               ("--cutoff-hz", ("-5", "0", "1e12", "1e-9", "nan", "fast")),
               ("--damping", ("-0.1", "1", "1e30", "nan")),
               ("--discrete", ("0 s", "-1 ms", "1e9 s", "1e-12 s", "ten")))


def fmu_variants(part: Path, n: int, seed: int) -> list[tuple[str, list, str]]:
    """``n`` ``rom PART --out v.fmu`` runs, each with one or two hostile options."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        chosen = rng.sample(FMU_OPTIONS, rng.choice((1, 1, 2)))
        args, what = [], []
        for flag, values in chosen:
            v = rng.choice(values)
            args += [flag, v]
            what.append(f"{flag}: {v}")
        out.append((f"fmu_{i:04d}", ["rom", str(part), *args], "; ".join(what)))
    return out


def _arguments(name: str, data, folder: Path, kind: str) -> list[str]:
    """The CLI's arguments for one variant (its file written into ``folder``)."""
    folder.mkdir(parents=True, exist_ok=True)
    if kind == "fmu":
        return [*data, "--out", str(folder / f"{name}.fmu")]
    path = folder / f"{name}.toml"
    path.write_text(toml_text(data))
    return [a.replace("{path}", str(path)) for a in COMMANDS[kind](str(folder / name))]


def run_one(name: str, data, what: str, folder: Path, time_limit: float = 60.0,
            memory_limit_gb: float = 4.0, source_dir: Path | None = None, kind: str = "description") -> Outcome:
    """One variant in a child process: its outcome (see the module text).  ``data``: a TOML file's dict (run
    through :data:`COMMANDS` [kind]), or the CLI's arguments (an FMU variant, ``kind = "fmu"``)."""
    cmd = [sys.executable, "-m", "flexdesign", *_arguments(name, data, folder, kind)]
    timer = "/usr/bin/time"
    if os.path.exists(timer):  # the child's own peak resident memory
        cmd = [timer, "-f", f"{PEAK_TAG} %M"] + cmd
    env = {**os.environ, "FLEXDESIGN_MEMORY_LIMIT_GB": str(memory_limit_gb)}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=source_dir or folder, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=time_limit)
        hang = False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        out, err = proc.communicate()
        hang = True
    seconds = time.perf_counter() - t0
    peak = 0.0
    kept = []
    for line in err.splitlines():
        if line.startswith(PEAK_TAG):
            peak = int(line.split()[-1]) * 1024 / 1e9
        elif not line.startswith(("Command terminated by signal", "Command exited with non-zero status")):
            kept.append(line)
    err = "\n".join(kept)
    err_lines = [line for line in err.strip().splitlines() if line.strip()]
    keys = {c.split(":")[0].strip() for c in what.split(";") if c.strip()}
    if hang:
        status, message = "hang", f"over {time_limit:g} s"
    elif peak > memory_limit_gb:
        status, message = "memory", f"peak {peak:.2f} GB"
    elif "Traceback" in err:
        status, message = "traceback", err.strip().splitlines()[-1]
    elif proc.returncode == 0:
        status, message = "ok", out.strip().splitlines()[0] if out.strip() else ""
        empty = _empty_figures(folder / name / "metrics.json") if kind == "simulation" else []
        warned = [line for line in err_lines if "warning" in line.lower()]
        if empty:
            status, message = "silent", f"metrics.json: {', '.join(empty[:5])} not finite"
        elif warned:
            status, message = "noisy", warned[0]
    elif proc.returncode == 2 and len(err_lines) == 1:
        message = err_lines[0]
        if "plant" in keys:  # a damaged ROM file is named as the file it is
            keys.add("ROM file")
        named = any(k.split(".")[-1].replace("_typo", "") in message or k in message
                    or ("." in k and f"{k.split('.')[0]}.*" in message) for k in keys)  # a table named as a whole
        status = "error" if named or "description" in message or "toml" in message.lower() else "unclear"
    else:
        status, message = "unclear", " | ".join(err_lines[-3:])
    return Outcome(name, what, status, seconds, peak, message)


def _empty_figures(path: Path) -> list[str]:
    """The dotted keys of ``metrics.json`` whose number is nan or infinite (a null is a figure that does not
    apply, e.g. the settling time of an axis that was not stepped, and says so in the printout)."""
    import math

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return ["metrics.json (unreadable)"]
    empty = []

    def walk(v, key):
        if isinstance(v, dict):
            for k, x in v.items():
                walk(x, f"{key}.{k}" if key else str(k))
        elif isinstance(v, list):
            for k, x in enumerate(v):
                walk(x, f"{key}.{k}")
        elif isinstance(v, float) and not math.isfinite(v):
            empty.append(key)

    walk(data, "")
    return empty
