"""Re-derive the figures the README prints (issue 26): every README command followed by lines starting with
``#   `` is run, and each such line must match a line the command prints — the same words, every number within
1 % (or, where the README writes ``< X``, at most X).  `make check-readme` runs them all; the suite runs the fast
ones (tests/test_readme.py).

    python benchmarks/check_readme.py [--only SUBSTRING]
"""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
RELATIVE = 0.01


def blocks(readme: Path = ROOT / "README.md") -> list[tuple[str, list[str]]]:
    """(command, its printed lines as the README gives them) for every command with ``#   `` lines after it."""
    out, inside, current = [], False, None
    for line in readme.read_text().splitlines():
        if line.startswith("```"):
            inside, current = not inside, None
            continue
        if not inside:
            continue
        if line.startswith("flexdesign ") or line.startswith("python "):
            current = (line.split("  #")[0].strip(), [])
            out.append(current)
        elif line.startswith("#   ") and current is not None:
            current[1].append(line[4:].strip())
        else:
            current = None
    return [b for b in out if b[1]]


def _shape(line: str) -> str:
    return re.sub(r"\s+", " ", NUMBER.sub("#", line.replace("< ", ""))).strip()


def compare(readme_line: str, printed: list[str]) -> str:
    """'' when a printed line carries the README line's words and figures; else why not."""
    shape = _shape(readme_line)
    candidates = [p for p in printed if _shape(p).startswith(shape)]
    if not candidates:
        return f"no printed line reads like {readme_line!r}"
    bounds = [m.start() for m in re.finditer(r"< ", readme_line)]
    wanted = [(float(m.group()), any(b + 2 == m.start() for b in bounds)) for m in NUMBER.finditer(readme_line)]
    for p in candidates:
        got = [float(m.group()) for m in NUMBER.finditer(p)][:len(wanted)]
        if all((g <= w) if bound else abs(g - w) <= RELATIVE * max(abs(w), 1e-300) for g, (w, bound) in zip(got, wanted)):
            return ""
    return f"README {readme_line!r}; printed {candidates[0]!r}"


def check(command: str, lines: list[str], folder: Path) -> list[str]:
    """Run one README command (outputs under ``folder``) and compare; the problems found."""
    args = shlex.split(command)
    exe = [sys.executable, "-m", "flexdesign"] if args[0] == "flexdesign" else [sys.executable]
    args = args[1:]
    for flag in ("--out", "--vtu", "--bode", "--parts"):  # written into a scratch folder, never the checkout
        if flag in args:
            k = args.index(flag) + 1
            args[k] = str(folder / Path(args[k]).name)
    run = subprocess.run(exe + args, cwd=ROOT, capture_output=True, text=True)
    printed = run.stdout.splitlines()
    if run.returncode != 0:
        return [f"{command}: exit {run.returncode}: {run.stderr.strip().splitlines()[-1:]}"]
    return [f"{command}: {why}" for why in (compare(line, printed) for line in lines) if why]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="run only the commands containing this text")
    args = ap.parse_args()
    problems, ran = [], 0
    with tempfile.TemporaryDirectory() as d:
        for k, (command, lines) in enumerate(blocks()):
            if args.only in command:
                ran += 1
                folder = Path(d) / str(k)
                folder.mkdir()
                problems += check(command, lines, folder)
    for p in problems:
        print(p)
    print(f"{ran} README commands re-run: {len(problems)} figures that differ")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
