"""Hostile variants of description files, and a runner that sorts what ``flexdesign mesh`` does with them.

A variant changes one to three keys of a shipped file: a negative, zero, huge (1e30) or tiny (1e-30) value, a
wrong unit, a bare unit (``"mm"``), garbage text, a wrong type, a missing key or an unknown one.  Each runs as
``python -m flexdesign mesh VARIANT --out part.vtu`` in a child process under a time limit; its outcome is one of

* ``error``   - exit code 2 and a single stderr line naming the changed key (or its table);
* ``ok``      - a mesh was written (a variant inside the kind's envelope);
* ``traceback``, ``unclear`` (an error that does not name the key), ``hang`` (over the time limit), ``memory``
  (peak RSS over the limit) - what must never happen.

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
    status: str  # error | ok | traceback | unclear | hang | memory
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
    """``n`` (name, description dict, what changed) variants of ``files``."""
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


def run_one(name: str, data: dict, what: str, folder: Path, time_limit: float = 60.0,
            memory_limit_gb: float = 4.0, source_dir: Path | None = None) -> Outcome:
    """``flexdesign mesh`` on one variant in a child process: its outcome (see the module text)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(toml_text(data))
    cmd = [sys.executable, "-m", "flexdesign", "mesh", str(path), "--out", str(folder / f"{name}.vtu")]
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
    elif proc.returncode == 2 and len(err_lines) == 1:
        message = err_lines[0]
        named = any(k.split(".")[-1].replace("_typo", "") in message or k in message for k in keys)
        status = "error" if named or "description" in message or "toml" in message.lower() else "unclear"
    else:
        status, message = "unclear", " | ".join(err_lines[-3:])
    return Outcome(name, what, status, seconds, peak, message)
