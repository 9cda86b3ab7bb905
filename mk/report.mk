# The report pipeline: logs → model → design → comparison → report, with real file dependencies.
#
#   make report [LOGS=dir] [CONFIG=file.toml] [OUT=dir] [BUILD=dir] [COMPARE_ARGS=...] [TUNE=dir]
#   (each step is its own target too: make model, make design, make compare)
#
# Each step is one cwstab command that writes atomically (a temporary file or a staged directory,
# renamed into place only when complete), so a failing step leaves the previous outputs and the
# previous report untouched and make stops with that command's one-line error.
# A step is rebuilt only when something it reads changed: its inputs, the cwstab sources it runs,
# which CONFIG (path and contents) or COMPARE_ARGS it was made with (see below). The venv is an
# order-only prerequisite: reinstalling it does not rebuild the reports (`make -B report` does).

LOGS ?= data
CONFIG ?=
OUT ?= reports
BUILD ?= build
# Extra options of `cwstab compare` (e.g. --plant motors, --scenario NAME).
COMPARE_ARGS ?=
# A `cwstab tune` output directory whose Pareto front the report shows (optional).
TUNE ?=

CWSTAB = $(BIN)/cwstab
# Logs named validation*.csv are held out (`cwstab identify --validate`); all other *.csv are fitted.
ALL_LOGS = $(sort $(wildcard $(LOGS)/*.csv))
VALIDATION_LOGS = $(filter $(LOGS)/validation%,$(ALL_LOGS))
LOG_FILES = $(filter-out $(VALIDATION_LOGS),$(ALL_LOGS))
VALIDATE_ARG = $(foreach v,$(VALIDATION_LOGS),--validate $(v))
CONFIG_ARG = $(if $(CONFIG),--config $(CONFIG))
# A missing config is not a make error: the command reports it ("cannot read config file").
CONFIG_FILE = $(wildcard $(CONFIG))

# Which config (path + content hash) and which COMPARE_ARGS the outputs were made with: each is
# recorded in a file rewritten only when it changes, so switching CONFIG (even to an older file)
# or editing it rebuilds what depends on it. Evaluated only for the pipeline's own goals.
CONFIG_ID_FILE := $(BUILD)/.config-id
COMPARE_ID_FILE := $(BUILD)/.compare-args-id
record = $(shell mkdir -p $(dir $(1)) && v='$(2)' && { [ -f $(1) ] && [ "$$(cat $(1))" = "$$v" ] || printf '%s\n' "$$v" > $(1); })
ifneq ($(filter report model design compare all,$(or $(MAKECMDGOALS),all)),)
$(call record,$(CONFIG_ID_FILE),$(CONFIG) $(if $(CONFIG_FILE),$(firstword $(shell sha256sum $(CONFIG_FILE)))))
$(call record,$(COMPARE_ID_FILE),$(COMPARE_ARGS))
endif
$(CONFIG_ID_FILE) $(COMPARE_ID_FILE):
	@mkdir -p $(@D) && touch $@

MODEL_TOML := $(BUILD)/model.toml
IDENT_DIR := $(BUILD)/identify
DESIGN_DIR := $(BUILD)/design
DESIGN_JSON := $(DESIGN_DIR)/design.json
COMPARE_DIR := $(OUT)/compare
METRICS_CSV := $(COMPARE_DIR)/metrics.csv
REPORT_MD := $(OUT)/report.md
REPORT_PDF := $(OUT)/report.pdf

# The cwstab sources each step runs (by package; the shared core is in every step).
PY_CORE = $(wildcard cwstab/*.py cwstab/cli/__init__.py)
PY_MODEL = $(PY_CORE) $(wildcard cwstab/identify/*.py cwstab/cli/identify.py)
PY_DESIGN = $(PY_CORE) $(wildcard cwstab/design/*.py cwstab/export/*.py cwstab/export/templates/* \
	cwstab/controllers/*.py cwstab/cli/design.py)
PY_COMPARE = $(PY_CORE) $(wildcard cwstab/design/*.py cwstab/controllers/*.py cwstab/simulate/*.py \
	cwstab/report/plots.py cwstab/cli/compare.py)
PY_REPORT = $(PY_CORE) $(wildcard cwstab/report/*.py cwstab/cli/report.py)

.PHONY: report model design compare

report: $(REPORT_MD) $(REPORT_PDF)
model: $(MODEL_TOML)
design: $(DESIGN_JSON)
compare: $(METRICS_CSV)

$(MODEL_TOML): $(ALL_LOGS) $(CONFIG_ID_FILE) $(PY_MODEL) | $(STAMP)
	@if [ -z "$(LOG_FILES)" ]; then echo "cwstab: error: $(LOGS): no *.csv logs (set LOGS=dir)" >&2; exit 2; fi
	@mkdir -p $(BUILD)
	$(CWSTAB) identify $(LOG_FILES) $(VALIDATE_ARG) $(CONFIG_ARG) --out $@ --report $(IDENT_DIR)

# With a cross compiler on the machine (`make firmware` installs one) the design step also measures the
# Cortex-M4F footprint for the report; without one it does not try to install anything.
FIRMWARE_ARG = $(if $(shell command -v arm-none-eabi-gcc),--target cortex-m4)

$(DESIGN_JSON): $(MODEL_TOML) $(CONFIG_ID_FILE) $(PY_DESIGN) | $(STAMP)
	$(CWSTAB) design $(MODEL_TOML) $(CONFIG_ARG) --out $(DESIGN_DIR) $(FIRMWARE_ARG)

# The comparison designs its controllers from the same model and config; it runs only after the
# design passed its checks (order-only: a new design.json alone does not re-run the simulations).
$(METRICS_CSV): $(MODEL_TOML) $(CONFIG_ID_FILE) $(COMPARE_ID_FILE) $(PY_COMPARE) | $(STAMP) $(DESIGN_JSON)
	$(CWSTAB) compare --model $(MODEL_TOML) $(CONFIG_ARG) --limit $(COMPARE_ARGS) --out $(COMPARE_DIR)

$(REPORT_MD) $(REPORT_PDF) &: $(MODEL_TOML) $(DESIGN_JSON) $(METRICS_CSV) $(CONFIG_ID_FILE) $(PY_REPORT) \
		$(if $(TUNE),$(wildcard $(TUNE)/pareto.csv)) | $(STAMP)
	$(CWSTAB) report --model $(MODEL_TOML) --design $(DESIGN_DIR) --compare $(COMPARE_DIR) \
		--identify $(IDENT_DIR) $(CONFIG_ARG) $(REPORT_SWEEP_ARG) $(if $(TUNE),--tune $(TUNE)) --out $(OUT)
