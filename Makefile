# make demo: set everything up and run the main job (scenario 1).
# make test: set everything up, run the whole test suite and check that README.md and docs/
# quote what the commands print (balance report --check).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BALANCE := $(VENV)/bin/balance
DEB_PACKAGES := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck clang
PARAMS ?= params/scenario1.toml
DESIGN ?= ankle-assist

.PHONY: setup venv toolchain demo test lint flash clean

setup: venv toolchain

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# Debian's cross compiler, newlib and QEMU, installed only when missing.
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
	@for design in paper corrected ankle-assist; do \
	  echo "== design $(STEM): $$design"; $(BALANCE) design --params $(PARAMS) --design $$design; \
	done
	$(BALANCE) generate
	$(BALANCE) check
	$(BALANCE) sil --params $(PARAMS) --json
	@for plant in paper derived; do for loop in cascade coupled; do \
	  echo "== simulate $(STEM), paper design: $$plant plant, $$loop loop"; \
	  $(BALANCE) simulate --params $(PARAMS) --plant $$plant --loop $$loop --plot figures; \
	done; done
	@for design in corrected ankle-assist; do \
	  echo "== simulate $(STEM), $$design design: derived plant, coupled loop"; \
	  $(BALANCE) simulate --params $(PARAMS) --design $$design --plot figures; \
	done
	$(BALANCE) figures --out figures --design ankle-assist --compare
	$(BALANCE) sweep --params $(PARAMS) --design ankle-assist --report --runs 50
	$(BALANCE) margins --params $(PARAMS) --design ankle-assist
	@for design in paper ankle-assist; do \
	  $(BALANCE) firmware --params $(PARAMS) --design $$design; \
	  $(BALANCE) pil --params $(PARAMS) --design $$design --json; \
	  $(BALANCE) hil --params $(PARAMS) --design $$design --json; \
	done

# Flash the flight image to an STM32F405 board on an ST-Link (openocd, or st-flash).
# DESIGN=ankle-assist by default (the one that holds the derived robot); DESIGN=paper works too.
flash: setup
	$(BALANCE) firmware --params $(PARAMS) --design $(DESIGN)
	@if command -v openocd >/dev/null; then \
	  openocd -f interface/stlink.cfg -f target/stm32f4x.cfg \
	    -c "program build/$(DESIGN)/$(STEM)/balance.elf verify reset exit"; \
	elif command -v st-flash >/dev/null; then \
	  st-flash --reset write build/$(DESIGN)/$(STEM)/balance.bin 0x08000000; \
	else echo "install openocd or stlink-tools (apt-get install openocd)"; exit 2; fi

test: setup
	$(VENV)/bin/ruff check balance derive codegen sim tests bench
	$(VENV)/bin/pytest
	$(BALANCE) report --check

lint: venv
	$(VENV)/bin/ruff check balance derive codegen sim tests bench

clean:
	rm -rf build out .pytest_cache
