# The front door (INTERFACES §1). The first target that needs it creates .venv/.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# make sim forwards the known variables (from the command line or the environment) and every other
# command-line variable, so that wire.sim refuses a misspelt one (UNTILL=5) with the list of known
# ones instead of make dropping it. Values are passed unexpanded and single-quoted (OUT with spaces).
SIM_VARS  := MISSION ROOM SEED UNTIL SPEED FAULTS OUT START MAP DEST TARGET SENSOR7 DEFUZZ TRACE VCD BUSLOG OVERWRITE WATCHDOG SONAR SONAR_IMAGE
MAKE_VARS := PYTHON SONAR_PORT BUS MAKEFLAGS MFLAGS MAKEOVERRIDES SHELL
CMDLINE_VARS = $(foreach v,$(.VARIABLES),$(if $(filter command line,$(origin $(v))),$(v)))
shell_quote = '$(subst ','\'',$(1))'
SIM_ARGS = $(strip $(foreach v,$(filter-out $(CMDLINE_VARS),$(SIM_VARS)),$(if $(value $(v)),$(call shell_quote,$(v)=$(value $(v))))) \
           $(foreach v,$(filter-out $(MAKE_VARS),$(CMDLINE_VARS)),$(call shell_quote,$(v)=$(value $(v)))))

.PHONY: sim test conformance bench clean firmware

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# make exits 2 for any failing recipe, so the program's own status (0 success or UNTIL reached,
# 1 mission failure or a process died, 2 bad input) is the last line: "exit status N".
# Scripts that need it as a status run $(PY) -m wire.sim directly.
sim: $(STAMP)
	@$(PY) -m wire.sim $(SIM_ARGS); status=$$?; echo "exit status $$status"; exit $$status

test: $(STAMP)
	$(PY) -m pytest

# SONAR_PORT=<serial device or pty>, BUS=<bus endpoint socket>: aim the kit at an outside device
conformance: $(STAMP)
	$(PY) -m pytest tests/conformance $(if $(SONAR_PORT),--sonar-port=$(SONAR_PORT)) $(if $(BUS),--bus=$(BUS))

# The sonar board's firmware (App. 3) for the AT89C55, compiled with SDCC into the committed image.
# SDCC's own output names (.asm/.rel/.lst/.map/...) go to a scratch directory; only the .ihx is kept.
FIRMWARE := emulators/firmware/sonar
SDCC_FLAGS := -mmcs51 --model-small --code-size 20480
firmware: $(FIRMWARE).ihx
$(FIRMWARE).ihx: $(FIRMWARE).c
	@command -v sdcc >/dev/null || { echo "make firmware: sdcc not found (apt-get install -y sdcc)"; exit 2; }
	@tmp=$$(mktemp -d) && cp $< $$tmp/sonar.c && (cd $$tmp && sdcc $(SDCC_FLAGS) sonar.c) && cp $$tmp/sonar.ihx $@ && rm -rf $$tmp
	@echo "make firmware: $@ (SDCC $$(sdcc --version | sed -n 's/.* \([0-9]*\.[0-9]*\.[0-9]*\) .*/\1/p'))"

bench: $(STAMP)
	$(PY) -m wire.bench

clean:
	rm -rf runs bench.json
