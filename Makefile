# Quickstart: `make demo` and `make test` on a machine with only Python 3 and pip.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEV_STAMP := $(VENV)/.installed-dev

.PHONY: demo test lint paper campaign compare bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e .
	touch $@

$(DEV_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

demo: $(STAMP)
	$(VENV)/bin/mj-saferl run --dynamics integrator --robots 10 --seed 0 --out runs/demo --overwrite --video
	@echo "demo: runs/demo/ holds summary.json, log.npz, video.mp4 and fig_*.png"

paper: $(STAMP)
	$(PY) scripts/reproduce_paper.py --out runs/paper

campaign: $(STAMP)
	$(PY) scripts/campaign.py --out runs/campaign

# every method on the same episodes (resumable: rerun to finish); report in runs/compare/report.md
compare: $(STAMP)
	$(PY) -m pip install --quiet -e '.[baselines]'
	$(VENV)/bin/mj-saferl compare --methods critic,critic+guard,potential-optimal,orca,cbf \
		--scenarios paper,antipodal,crossing,dense-random --robots 10 --dynamics integrator,unicycle \
		--seeds 5 --set control_period=0.01 --out runs/compare

bench: $(STAMP)
	$(PY) scripts/bench_speed.py
	$(PY) scripts/bench_render.py

# lint: ruff's lint rules, ruff's formatting (`ruff format mj_saferl tests scripts examples` fixes it) and
# mypy over the modules outside the numba kernel
lint: $(DEV_STAMP)
	$(VENV)/bin/ruff check mj_saferl tests scripts examples
	$(VENV)/bin/ruff format --check mj_saferl tests scripts examples
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest -q

clean:
	rm -rf $(VENV) runs build *.egg-info
