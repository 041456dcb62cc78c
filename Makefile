# The two Quickstart commands (README) are `make reproduce` and `make test`; each sets up .venv
# from pyproject.toml on a fresh machine first. The other targets regenerate the rest of results/.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
MJ := $(BIN)/memetic-mj
VIDEO := --episodes 2 --camera both --size 480x352 --fps 25 --no-progress

.PHONY: reference confirm reproduce ablate test lint docs bench validate mujoco videos calibrate mutants mutants-resume size transfer regimes fleets fleets-rig encodings encodings-rig clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,ray,gym,tensorboard,mlflow,docs]"
	touch $(STAMP)

reproduce: $(STAMP)
	$(MJ) reproduce --backend kinematic --runs 100 --executor processes

# -n auto: one test process per core (pytest-xdist), each test file kept in one process (its
# module fixtures, and the Ray tests, which must not start clusters side by side)
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadfile

# the committed reference pages docs/reference/cli.md and config.md, from the parser and the config
# dataclasses (a test fails when they drift)
reference: $(STAMP)
	$(BIN)/python -c "from memetic_mj.cli import write_reference_pages; write_reference_pages()"

# the documentation site into site/ (--strict: a broken link or a missing page fails)
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

lint: $(STAMP)
	$(BIN)/ruff check memetic_mj tests benchmarks

validate: $(STAMP)
	$(MJ) validate --learning --sweep --out results/validation

mujoco: $(STAMP)
	$(MJ) reproduce --backend mujoco --runs 10 --trials-pop 400 --executor processes --chunk-runs 2
	$(MJ) compare results/kinematic results/mujoco --out results/mujoco/COMPARISON.md

videos: $(STAMP)
	mkdir -p results/videos
	$(MJ) render --policy results/kinematic/rl $(VIDEO) --out results/videos/rl.mp4 --still results/videos/rl.png
	$(MJ) render --policy results/kinematic/ga_k1 $(VIDEO) --out results/videos/ga.mp4 --still results/videos/ga.png
	$(MJ) render --policy results/kinematic/memetic $(VIDEO) --out results/videos/memetic.mp4 --still results/videos/memetic.png

bench: $(STAMP)
	$(MJ) bench --json results/bench.json

ablate: $(STAMP)
	$(MJ) ablate --executor processes

calibrate: $(STAMP)
	$(BIN)/python benchmarks/calibrate_fig2.py --runs 100 --trials 1000 --out results/calibration/fig2_calibration.csv

size: $(STAMP)
	$(BIN)/python benchmarks/size.py --json results/stats/size.json --md results/stats/SIZE.md

# the studies that ran on the 12.5 ms rig stay on it now that the 25 ms rig is the default (models/rig_12p5ms/)
RIG12 := --model rig_12p5ms/truck_trailer.xml

# the learned tables of the kinematic study across physics regimes (resumes from results/transfer/jobs)
transfer: $(STAMP)
	$(MJ) transfer results/kinematic/rl results/kinematic/sarsa results/kinematic/ga_k1 results/kinematic/memetic $(RIG12) --executor processes --out results/transfer

# the regimes study: RL, GA k=1 and memetic learning at 2 m/s on the rig, from scratch and warm
# from results/kinematic, with kinematic references (memetic_mj/studies/regimes.toml), and videos
# of a kinematic-trained policy and a rig-trained one in that regime
REGIME := --regime speed_mps=2
regimes: $(STAMP)
	$(MJ) reproduce --study memetic_mj/studies/regimes.toml --backend mujoco --runs 10 --executor processes --out results/regimes
	$(MJ) render --policy results/kinematic/memetic $(REGIME) $(RIG12) --pick failure $(VIDEO) --out results/regimes/kinematic_trained.mp4 --still results/regimes/kinematic_trained.png
	$(MJ) render --policy results/regimes/memetic_warm $(REGIME) $(RIG12) --pick success $(VIDEO) --out results/regimes/rig_trained.mp4 --still results/regimes/rig_trained.png

fleets: $(STAMP)
	$(MJ) reproduce --study memetic_mj/studies/fleets.toml --backend kinematic --runs 100 --executor processes --out results/fleets

# meme encodings (issue "Different meme encodings"): each learner on the paper's grid, a non-uniform
# grid, tile coding and distance bands (memetic_mj/studies/encodings.toml), then grid against tile
# coding on the rig at 2 m/s (encodings_rig.toml, a sequential design of 10 and 20 runs)
encodings: $(STAMP)
	$(MJ) reproduce --study memetic_mj/studies/encodings.toml --backend kinematic --runs 100 --executor processes --out results/encodings

encodings-rig: $(STAMP)
	$(MJ) reproduce --study memetic_mj/studies/encodings_rig.toml --backend mujoco --out results/encodings_rig --executor local --chunk-runs 2 --threads 1 --no-progress

fleets-rig: $(STAMP)
	$(MJ) reproduce --study memetic_mj/studies/fleets_rig.toml --backend mujoco --runs 10 --executor processes --chunk-runs 1 --out results/fleets_rig

# process ids must not wrap under mutmut's timeout checker (benchmarks/mutation_state.py's doc):
# raise kernel.pid_max where that is allowed, else warn
PID_MAX = test "$$(cat /proc/sys/kernel/pid_max 2>/dev/null || echo 4194304)" -ge 4194304 || (echo 4194304 > /proc/sys/kernel/pid_max) 2>/dev/null || echo "warning: kernel.pid_max is below 4194304: process ids may wrap and read as timeouts (benchmarks/mutation_state.py retry-timeouts)"

mutants: $(STAMP)
	rm -rf mutants
	mkdir -p mutants && ln -sfn ../results mutants/results && ln -sfn ../docs mutants/docs  # the tests that read committed results and the docs' examples find them
	@$(PID_MAX)
	$(BIN)/mutmut run --max-children 2 > /dev/null || true
	$(BIN)/python benchmarks/mutation_state.py save
	$(BIN)/python benchmarks/mutation_report.py --out results/mutation/mutation.json

# the same run, resumed from the verdicts committed in results/mutation/state.json.gz: only mutants
# without one, those of functions whose source changed and those that changed tests reach are run
mutants-resume: $(STAMP)
	test -d mutants || $(BIN)/python benchmarks/mutation_state.py restore
	ln -sfn ../results mutants/results && ln -sfn ../docs mutants/docs
	@$(PID_MAX)
	$(BIN)/mutmut run --max-children 2 > /dev/null || true
	$(BIN)/python benchmarks/mutation_state.py save
	$(BIN)/python benchmarks/mutation_report.py --out results/mutation/mutation.json

clean:
	rm -rf $(VENV)

# the confirmatory study of the paper on the rig (memetic_mj/studies/paper_confirm.toml, committed
# before its runs): its sequential design look by look on one core, resuming exactly from the
# chunks under results/mujoco_confirm, up to its cap; its compute is in results/mujoco_confirm/compute.json;
# then the 10-run pilot's verdicts (results/mujoco) beside its own, in COMPARISON.md
confirm: $(STAMP)
	$(MJ) reproduce --study memetic_mj/studies/paper_confirm.toml --backend mujoco --out results/mujoco_confirm --executor local --chunk-runs 2 --threads 1 --no-progress
	$(MJ) compare results/mujoco results/mujoco_confirm --out results/mujoco_confirm/COMPARISON.md
