# gdgaco-mav: two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo demo-offline test test-fast fuzz bench missions experiments clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[test]'
	$(BIN)/python -m gdgaco_mav.plan.warmup  # compile the numba kernels into their on-disk cache
	touch $(STAMP)

# The main job: the companion daemon flies a copter against the fake autopilot with a crossing
# ADS-B intruder, events live, picture at the end (sitl_tests/demo.py, docs/service.md).
demo: $(STAMP)
	@mkdir -p out
	$(BIN)/python -m sitl_tests.demo --out out

# Offline planning: terrain picture, a mission file for QGroundControl, report and picture.
demo-offline: $(STAMP)
	@mkdir -p out
	$(BIN)/gdgaco-mav terrain gdgaco_mav/data/taunus_srtm3_N50E008_crop.tif --plot out/terrain.png
	$(BIN)/gdgaco-mav plan --dem gdgaco_mav/data/taunus_srtm3_N50E008_crop.tif --start 50.20,8.47 --goal 50.15,8.60 \
	  --vehicle copter --out out/demo.plan --report out/demo.json --plot out/demo.png
	@echo "terrain picture:            out/terrain.png"
	@echo "mission (QGroundControl):   out/demo.plan   (open in QGC: Plan > Open)"
	@echo "report:                     out/demo.json"
	@echo "picture (map + profile):    out/demo.png"

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# The long run of the file-format fuzzers (`make test` runs them short): FUZZ_SECONDS per format,
# coverage-guided with atheris (the [fuzz] extra; hypothesis with many examples without it).
# Crashing inputs go to out/fuzz/<format>/; the last lines give cases, crashes and cases/s.
FUZZ_SECONDS ?= 60
TRAFFIC_FUZZ_EXAMPLES ?= 2000
fuzz: $(STAMP)
	-$(BIN)/pip install --quiet -c constraints.txt -e '.[fuzz]'
	$(BIN)/python -m tests.fuzz.run_fuzz --seconds $(FUZZ_SECONDS)
	# MAVLink telemetry and traffic streams: 2000 hypothesis cases per test (~2.5 min; docs/performance.md)
	GDGACO_FUZZ_EXAMPLES=$(TRAFFIC_FUZZ_EXAMPLES) $(BIN)/python -m pytest -q -p no:cacheprovider tests/fuzz/test_traffic_fuzz.py --durations=0

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do m=$$(basename $$f .py); echo "== $$m"; $(BIN)/python -m benchmarks.$$m || exit 1; done

# Example missions from real tiles (../shared/data): see missions/README.md
SHARED_DATA ?= ../shared/data
missions: $(STAMP)
	@mkdir -p missions
	$(BIN)/gdgaco-mav plan --dem $(SHARED_DATA)/srtm3/N50E009.hgt --start 50.30,9.20 --goal 50.36,9.32 \
	  --vehicle ugv --out missions/ugv_spessart.waypoints --report missions/ugv_spessart.json --plot missions/ugv_spessart.png
	$(BIN)/gdgaco-mav plan --dem $(SHARED_DATA)/srtm3/N44W072.hgt --start 44.22,-71.40 --goal 44.27,-71.30 \
	  --vehicle copter --out missions/copter_white_mountains.plan --report missions/copter_white_mountains.json \
	  --plot missions/copter_white_mountains.png
	$(BIN)/gdgaco-mav plan --dem $(SHARED_DATA)/urban/tud-dsm-5m.tif --start 51.999295,4.386931 --goal 52.002979,4.388679 \
	  --vehicle ugv --margin 1000 --out missions/urban_delft_ugv.waypoints --report missions/urban_delft_ugv.json \
	  --plot missions/urban_delft_ugv.png
	$(BIN)/gdgaco-mav plan --dem gdgaco_mav/data/taunus_srtm3_N50E008_crop.tif --start 50.10,8.50 --goal 50.06,8.60 \
	  --vehicle ugv --obstacles missions/obstacles_taunus.toml --out missions/ugv_taunus_obstacles.waypoints \
	  --report missions/ugv_taunus_obstacles.json --plot missions/ugv_taunus_obstacles.png

clean:
	rm -rf $(VENV) out .pytest_cache
