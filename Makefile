# The two commands of the README: `make run` (main job) and `make test`; both install what they need.
PYTHON ?= python3
APT_PACKAGES = calculix-ccx libglu1-mesa libxcursor1 libxinerama1 libxft2 libxrender1 libgl1 time

.PHONY: system install run test benchmark

system:  # CalculiX (verification) and the X/GL libraries the gmsh wheel links against
	@if command -v apt-get >/dev/null; then \
	  (dpkg -s $(APT_PACKAGES) >/dev/null 2>&1) || \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PACKAGES) >/dev/null); fi

install: system
	$(PYTHON) -m pip install -q -e ".[test]"

run: install  # the main job: studies/li2021.toml (a finished point is reused; delete reports/li2021 to redo it)
	flexdesign study studies/li2021.toml --out reports/li2021 --workers 2 --resume

test: install
	$(PYTHON) -m pytest -q

benchmark: install
	$(PYTHON) benchmarks/vs_calculix.py
