# The two commands of the README: `make run` (main job) and `make test`; both install what they need into a
# virtual environment of their own (.venv: a bare Debian/Ubuntu python3 refuses pip installs, PEP 668).
# Afterwards `. .venv/bin/activate` puts `flexdesign` on the PATH.
PYTHON ?= python3
VENV = .venv
BIN = $(VENV)/bin
# CalculiX (verification), the X/GL libraries the gmsh wheel links against, EGL and Mesa's software renderer
# (VTK's off-screen pictures without a display), python3-venv (ensurepip), time, gcc (the FMU export compiles
# its binary)
APT_PACKAGES = calculix-ccx libglu1-mesa libxcursor1 libxinerama1 libxft2 libxrender1 libgl1 libegl1 libegl-mesa0 \
	libgl1-mesa-dri time python3-venv gcc

.PHONY: system install run test benchmark check-readme

system:
	@if command -v apt-get >/dev/null; then \
	  (dpkg -s $(APT_PACKAGES) >/dev/null 2>&1) || \
	  ( (command -v sudo >/dev/null && [ "$$(id -u)" != 0 ] && SUDO=sudo || SUDO=); \
	    $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $(APT_PACKAGES) >/dev/null); fi

$(BIN)/python: | system
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

install: system $(BIN)/python
	$(BIN)/python -m pip install -q -e ".[test]"

run: install  # the main job: studies/li2021.toml (a finished point is reused; delete reports/li2021 to redo it)
	$(BIN)/flexdesign study studies/li2021.toml --out reports/li2021 --workers 2 --resume

test: install  # on two processes (pytest-xdist): CI's two cores
	$(BIN)/python -m pytest -q -n 2

benchmark: install  # the slow tests (convergence series, the monolithic comparisons), then flexdesign against CalculiX
	$(BIN)/python -m pytest -q -m slow
	$(BIN)/python benchmarks/vs_calculix.py
	$(BIN)/python benchmarks/sensitivities.py --size "1.6 mm"
	$(BIN)/python benchmarks/cad_export.py
	$(BIN)/python benchmarks/convergence_parts.py

check-readme: install  # every figure the README prints after a command, re-derived (the suite runs the fast ones)
	$(BIN)/python benchmarks/check_readme.py
