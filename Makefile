# make demo: set everything up and run the main job (scenario 1).
# make test: set everything up, run the whole test suite and check that README.md and docs/
# quote what the commands print (balance report --check).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BALANCE := $(VENV)/bin/balance
DEB_PACKAGES := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck clang openocd
PARAMS ?= params/scenario1.toml
DESIGN ?= gyro-lqg

.PHONY: setup venv toolchain demo test lint flash clean

setup: venv toolchain

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# Debian's cross compiler, newlib, QEMU, cppcheck, clang and openocd, installed only when missing.
toolchain:
	@missing=""; \
	for pkg in $(DEB_PACKAGES); do dpkg -s $$pkg >/dev/null 2>&1 || missing="$$missing $$pkg"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi

STEM = $(basename $(notdir $(PARAMS)))

demo: setup
	$(BALANCE) audit
	@for design in paper corrected ankle-assist gyro-lqg; do \
	  echo "== design $(STEM): $$design"; $(BALANCE) design --params $(PARAMS) --design $$design; \
	done
	$(BALANCE) generate
	$(BALANCE) check
	$(BALANCE) sil --params $(PARAMS) --json
	@for plant in paper derived; do for loop in cascade coupled; do \
	  echo "== simulate $(STEM), paper design: $$plant plant, $$loop loop"; \
	  $(BALANCE) simulate --params $(PARAMS) --design paper --plant $$plant --loop $$loop --plot figures; \
	done; done
	@for design in corrected ankle-assist gyro-lqg; do \
	  echo "== simulate $(STEM), $$design design: derived plant, coupled loop"; \
	  $(BALANCE) simulate --params $(PARAMS) --design $$design --plot figures; \
	done
	$(BALANCE) figures --out figures --compare
	$(BALANCE) sweep --params $(PARAMS) --design gyro-lqg --report --runs 50
	$(BALANCE) margins --params $(PARAMS) --design gyro-lqg
	@mkdir -p build
	@echo "== identify a robot other than the file's from a simulated experiment (README: Identify your robot)"
	$(BALANCE) experiment --params $(PARAMS) --out build/experiment.csv --simulate \
	  --robot m=4.6494 --robot M=2.37 --robot y_m=0.038808 --robot b=4.512 --robot delay_steps=2
	$(BALANCE) identify --log build/experiment.csv --params $(PARAMS) --plot figures
	@for design in paper gyro-lqg; do \
	  $(BALANCE) firmware --params $(PARAMS) --design $$design; \
	  $(BALANCE) pil --params $(PARAMS) --design $$design --json; \
	  $(BALANCE) hil --params $(PARAMS) --design $$design --json; \
	done
	$(BALANCE) hil --params $(PARAMS) --duration 4 --fault push@2
	@mkdir -p build && sed 's/FILL IN/demo: marked filled in, the shipped values/g' \
	  codegen/firmware_src/boards/stm32f405/hal_board.c > build/demo_board.c
	@for design in gyro-lqg ankle-assist; do \
	  echo "== the pre-flash gate, $$design design (--dry-run; build/demo_board.c: the STM32F405 start, marked filled in)"; \
	  $(BALANCE) flash --params $(PARAMS) --design $$design --board build/demo_board.c --dry-run || true; \
	done

# Prove the controller (balance flash: fresh, board file, simulate, margins, HIL), then
# program and verify the flight image with openocd over an ST-Link. DESIGN=gyro-lqg by
# default; BOARD=board/hal_board.c (yours: `balance firmware --init-board` writes its start).
BOARD ?= board/hal_board.c
flash: setup
	$(BALANCE) flash --params $(PARAMS) --design $(DESIGN) --board $(BOARD)

# PYTHONHASHSEED: every set and dict of symbols iterates in the same order on every run.
# Bytecode is cached even where the environment says not to (PYTHONDONTWRITEBYTECODE):
# pytest then rewrites a test module's asserts once, not in every worker on every run.
CACHED_BYTECODE := env -u PYTHONDONTWRITEBYTECODE
# The report check runs beside the tests, at the lowest priority, and its log is printed after
# them: it takes the cores the tests leave idle (their start, their end, a test waiting on
# QEMU). Being starved makes it slower, never different: no check depends on the host's speed
# (the HIL over the UART runs in lockstep, the semihosting HIL stops the guest for each call).
test: setup
	$(VENV)/bin/ruff check balance derive codegen sim tests bench examples
	@mkdir -p build; \
	$(CACHED_BYTECODE) nice -n 19 $(BALANCE) report --check > build/report-check.log 2>&1 & checking=$$!; \
	trap 'kill $$checking 2>/dev/null' INT TERM; \
	$(CACHED_BYTECODE) PYTHONHASHSEED=0 $(VENV)/bin/pytest -n auto; tests=$$?; \
	wait $$checking; checked=$$?; \
	echo "== balance report --check"; cat build/report-check.log; \
	[ $$tests -eq 0 ] && [ $$checked -eq 0 ]

lint: venv
	$(VENV)/bin/ruff check balance derive codegen sim tests bench examples

clean:
	rm -rf build out .pytest_cache
