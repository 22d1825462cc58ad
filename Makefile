# Two commands do everything on a fresh machine:
#   make demo   set up (.venv, package, libusb) and run the fusion demo on the bundled frames
#   make test   set up and run lint, format check and the test suite
VENV ?= .venv
BIN := $(VENV)/bin
DEMO_OUT ?= demo_out

.PHONY: setup demo test lint format clean

setup:
	@bash scripts/setup.sh

demo: setup
	$(BIN)/lidarcam fuse --kitti datasets/samples/kitti --frame 000134 --boxes labels --out $(DEMO_OUT)
	$(BIN)/lidarcam fuse --kitti datasets/samples/kitti --frame 000114 --model default --out $(DEMO_OUT)/detector
	$(BIN)/lidarcam bench kitti --kitti datasets/samples/kitti --boxes labels --out $(DEMO_OUT)/bench
	@echo "demo: results in $(DEMO_OUT)/: 000134.json + 000134_fusion.png (label boxes),"
	@echo "      detector/000114.json + detector/000114_fusion.png (bundled YOLOX-Nano), bench/summary.json"

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest -q

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(DEMO_OUT) $(DEMO_OUT).prev $(DEMO_OUT).failed .pytest_cache
