# The report pipeline: logs → model → design → comparison → report, with real file dependencies.
#
#   make report [LOGS=dir] [CONFIG=file.toml] [OUT=dir] [BUILD=dir] [COMPARE_ARGS=...] [TUNE=dir]
#   (each step is its own target too: make model, make design, make compare)
#
#   make report PROJECT=rig/cwstab.toml [PROJECT_OUT=dir]
#   the same pipeline on a project file's own logs, identify options, τmax and scenarios: one
#   `cwstab run PROJECT` (docs/report.md), staged as a whole into the project's output directory
#   (PROJECT_OUT, else the file's [project] out, else reports/NAME); LOGS, CONFIG, COMPARE_ARGS do not apply.
#
# Each step is one cwstab command that writes atomically (a temporary file or a staged directory,
# renamed into place only when complete), so a failing step leaves the previous outputs and the
# previous report untouched and make stops with that command's one-line error.
# A step is rebuilt only when something it reads changed: its inputs, the cwstab sources it runs,
# which CONFIG (path and contents) or COMPARE_ARGS it was made with (see below). The venv is an
# order-only prerequisite: reinstalling it does not rebuild the reports (`make -B report` does).
#
# Every user-supplied value (LOGS, CONFIG, OUT, BUILD, BIN, COMPARE_ARGS and the log file names)
# reaches the shell single-quoted by `sq` (an embedded ' becomes '\''), so a log named
# `$(touch PWNED).csv`, or with quotes or backticks, is an argument, never shell code; the config
# id is recorded with make's own $(file) function, not through a shell. What make itself cannot
# carry is refused before any command runs: ';' or ':' in LOGS, CONFIG, OUT or BUILD (make stops),
# a log name with a blank (make splits it), a backslash or a glob character, or with one of ; : | = % (make reads them as rule
# syntax in a prerequisite list) — the model step prints one `cwstab: error:` line (docs/safety.md).

LOGS ?= data
CONFIG ?=
OUT ?= reports
BUILD ?= build
# Extra options of `cwstab compare` (e.g. --plant motors, --scenario NAME).
COMPARE_ARGS ?=
# A `cwstab tune` output directory whose Pareto front the report shows (optional).
TUNE ?=

PROJECT ?=
PROJECT_OUT ?=

$(foreach v,LOGS CONFIG OUT BUILD PROJECT PROJECT_OUT,$(if $(findstring ;,$($(v)))$(findstring :,$($(v))),\
  $(error cwstab: error: $(v)=$($(v)): a path for make may not contain ';' or ':')))
# sq: one shell word, single-quoted; sqlist: each make word of a list single-quoted.
sq = '$(subst ','\'',$(1))'
sqlist = $(foreach w,$(1),$(call sq,$(w)))
CWSTAB = $(call sq,$(BIN))/cwstab
# Logs named validation*.csv are held out (`cwstab identify --validate`); all other *.csv are fitted.
ALL_LOGS = $(sort $(wildcard $(LOGS)/*.csv))
VALIDATION_LOGS = $(filter $(LOGS)/validation%,$(PREREQ_LOGS))
LOG_FILES = $(filter-out $(VALIDATION_LOGS),$(PREREQ_LOGS))
# Names make would misread as rule syntax (; : | = %) in a prerequisite list are refused, never a prerequisite;
# a name with a blank comes out of $(wildcard) as fragments that are not files: dropped here, and
# the model step refuses to run when fewer logs remain than the directory holds.
unsafe_word = $(or $(findstring ;,$(1)),$(findstring :,$(1)),$(findstring |,$(1)),$(findstring =,$(1)),$(findstring %,$(1)))
UNSAFE_LOGS = $(strip $(foreach f,$(ALL_LOGS),$(if $(call unsafe_word,$(f)),$(f))))
PREREQ_LOGS = $(strip $(foreach f,$(ALL_LOGS),$(if $(call unsafe_word,$(f)),,$(wildcard $(f)))))
UNSAFE_MSG = cwstab: error: $(firstword $(UNSAFE_LOGS)): a log name may not contain any of ; : | = % (make reads them as rule syntax); rename it
N_CSV = $(strip $(shell find $(call sq,$(LOGS))/ -maxdepth 1 -name '[!.]*.csv' 2>/dev/null | wc -l))
BLANK_MSG = cwstab: error: $(LOGS): $(N_CSV) *.csv logs but only $(words $(PREREQ_LOGS)) usable by make: a log name may not contain blanks, backslashes or glob characters; rename it
VALIDATE_ARG = $(foreach v,$(VALIDATION_LOGS),--validate $(call sq,$(v)))
CONFIG_ARG = $(if $(CONFIG),--config $(call sq,$(CONFIG)))
# A missing config is not a make error: the command reports it ("cannot read config file").
CONFIG_FILE = $(wildcard $(CONFIG))

# Which config (path + content hash) and which COMPARE_ARGS the outputs were made with: each is
# recorded in a file rewritten only when it changes, so switching CONFIG (even to an older file)
# or editing it rebuilds what depends on it. Evaluated only for the pipeline's own goals.
CONFIG_ID_FILE := $(BUILD)/.config-id
COMPARE_ID_FILE := $(BUILD)/.compare-args-id
# same = T when the two strings are equal; record rewrites file $(1) only when its text is not $(2).
same = $(if $(subst _$(1),,_$(2))$(subst _$(2),,_$(1)),,T)
record = $(if $(call same,$(file <$(1)),$(2)),,$(shell mkdir -p $(call sq,$(dir $(1))))$(file >$(1),$(2)))
ifeq ($(PROJECT),)
ifneq ($(filter report model design compare all,$(or $(MAKECMDGOALS),all)),)
$(call record,$(CONFIG_ID_FILE),$(CONFIG) $(if $(CONFIG_FILE),$(firstword $(shell sha256sum -- $(call sq,$(CONFIG_FILE))))))
$(call record,$(COMPARE_ID_FILE),$(COMPARE_ARGS))
endif
endif
$(CONFIG_ID_FILE) $(COMPARE_ID_FILE):
	@mkdir -p $(call sq,$(@D)) && touch $(call sq,$@)

MODEL_TOML := $(BUILD)/model.toml
IDENT_DIR := $(BUILD)/identify
DESIGN_DIR := $(BUILD)/design
DESIGN_JSON := $(DESIGN_DIR)/design.json
COMPARE_DIR := $(OUT)/compare
METRICS_CSV := $(COMPARE_DIR)/metrics.csv
REPORT_MD := $(OUT)/report.md
REPORT_PDF := $(OUT)/report.pdf

# The cwstab sources each step runs (by package; the shared core is in every step).
PY_CORE = $(wildcard cwstab/*.py cwstab/cli/__init__.py cwstab/cli/options.py cwstab/steps/*.py cwstab/artifacts/*.py)
PY_MODEL = $(PY_CORE) $(wildcard cwstab/identify/*.py cwstab/cli/identify.py)
PY_DESIGN = $(PY_CORE) $(wildcard cwstab/design/*.py cwstab/estimators/*.py cwstab/export/*.py cwstab/verify/*.py \
	cwstab/export/templates/* cwstab/export/target/* cwstab/controllers/*.py cwstab/cli/design.py \
	cwstab/report/target_section.py $(if $(FIRMWARE_ARG),cwstab/simulate/*.py cwstab/sweep/*.py))
PY_COMPARE = $(PY_CORE) $(wildcard cwstab/design/*.py cwstab/estimators/*.py cwstab/controllers/*.py \
	cwstab/simulate/*.py cwstab/compare/*.py cwstab/cli/compare.py)
PY_REPORT = $(PY_CORE) $(wildcard cwstab/report/*.py cwstab/compare/*.py cwstab/cli/report.py)

.PHONY: report model design compare

ifeq ($(PROJECT),)
report: $(REPORT_MD) $(REPORT_PDF)
else
# a project file: its own pipeline, rerun every time (cwstab run stages the whole output directory)
report: | $(STAMP)
	$(CWSTAB) run $(call sq,$(PROJECT)) $(if $(PROJECT_OUT),--out $(call sq,$(PROJECT_OUT)))
endif
model: $(MODEL_TOML)
design: $(DESIGN_JSON)
compare: $(METRICS_CSV)

$(MODEL_TOML): $(PREREQ_LOGS) $(CONFIG_ID_FILE) $(PY_MODEL) | $(STAMP)
	$(if $(UNSAFE_LOGS),@printf '%s\n' $(call sq,$(UNSAFE_MSG)) >&2; exit 2)
	$(if $(call same,$(words $(PREREQ_LOGS)),$(N_CSV)),,@printf '%s\n' $(call sq,$(BLANK_MSG)) >&2; exit 2)
	$(if $(LOG_FILES),,@printf '%s\n' $(call sq,cwstab: error: $(LOGS): no *.csv logs (set LOGS=dir)) >&2; exit 2)
	@mkdir -p $(call sq,$(BUILD))
	$(CWSTAB) identify $(call sqlist,$(LOG_FILES)) $(VALIDATE_ARG) $(CONFIG_ARG) --out $(call sq,$@) \
		--report $(call sq,$(IDENT_DIR))

# With a cross compiler on the machine (`make firmware` or `make pil-tools` installs one) the design step
# also measures the design on the Cortex-M4F (cwstab/verify/on_target.py): the footprint of both builds,
# the DAQP iteration bound over the scenario, sweep-ensemble and box states, and — when qemu-system-arm
# is installed too — the processor-in-the-loop suite of both builds; design.md and the report's "On the
# target" section state them (docs/pil.md). That adds ≈ 12 s to the design step (≈ 20 s in all); without
# the tools it installs nothing and the report says how to get the figures.
FIRMWARE_ARG = $(if $(shell command -v arm-none-eabi-gcc),--target cortex-m4)

$(DESIGN_JSON): $(MODEL_TOML) $(CONFIG_ID_FILE) $(PY_DESIGN) | $(STAMP)
	$(CWSTAB) design $(call sq,$(MODEL_TOML)) $(CONFIG_ARG) --out $(call sq,$(DESIGN_DIR)) $(FIRMWARE_ARG)

# The comparison simulates exactly the gains of design.json (`compare --design`: what flies), with the
# settings the design was made with; it runs after the design passed its checks.
$(METRICS_CSV): $(DESIGN_JSON) $(CONFIG_ID_FILE) $(COMPARE_ID_FILE) $(PY_COMPARE) | $(STAMP)
	$(CWSTAB) compare --design $(call sq,$(DESIGN_DIR)) $(CONFIG_ARG) --limit $(call sqlist,$(COMPARE_ARGS)) \
		--out $(call sq,$(COMPARE_DIR))

# The sensors section's optional inputs (docs/report.md): `cwstab compare --sensors ... --out $(COMPARE_DIR)` and
# `cwstab limit --causal-chatter N --sensor-sets --out $(OUT)/limit` (minutes per scenario: never run here).
SENSOR_INPUTS = $(wildcard $(COMPARE_DIR)/sensor_metrics.csv $(COMPARE_DIR)/compare_sensors.png \
	$(OUT)/limit/causal_sensor_sets.csv)

$(REPORT_MD) $(REPORT_PDF) &: $(MODEL_TOML) $(DESIGN_JSON) $(METRICS_CSV) $(CONFIG_ID_FILE) $(PY_REPORT) \
		$(SENSOR_INPUTS) $(if $(TUNE),$(wildcard $(TUNE)/pareto.csv)) | $(STAMP)
	$(CWSTAB) report --model $(call sq,$(MODEL_TOML)) --design $(call sq,$(DESIGN_DIR)) \
		--compare $(call sq,$(COMPARE_DIR)) --identify $(call sq,$(IDENT_DIR)) $(CONFIG_ARG) $(REPORT_SWEEP_ARG) \
		$(if $(TUNE),--tune $(call sq,$(TUNE))) --out $(call sq,$(OUT))
