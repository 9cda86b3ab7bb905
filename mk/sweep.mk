# (user-supplied values reach the shell single-quoted by report.mk's `sq`/`sqlist`: docs/safety.md)
# `make sweep` (and, through `make report`, the report's robustness section): a small Monte Carlo sweep
# over the identified model's covariance, IMU noise and Dryden turbulence on the local cores.
#
#   make sweep [SWEEP_SAMPLES=200] [SWEEP_ARGS=...]      → $(OUT)/sweep (sweep.parquet, summary.csv, sweep.md)
#
# Cost with the defaults (200 samples × step_15lb, step_30lb, turbulence × 3 controllers = 1.08 M closed-loop
# steps): 10 s of CPU, figures and worst-case reruns included (46 s wall on the shared 2-CPU machine;
# docs/sweep.md). `make report SWEEP_SAMPLES=0` leaves the sweep out.
SWEEP_SAMPLES ?= 200
SWEEP_ARGS ?=
SWEEP_DIR := $(OUT)/sweep
SWEEP_PARQUET := $(SWEEP_DIR)/sweep.parquet
PY_SWEEP = $(PY_CORE) $(wildcard cwstab/sweep/*.py cwstab/simulate/*.py cwstab/artifacts/sweep.py cwstab/cli/sweep.py)

.PHONY: sweep
sweep: $(SWEEP_PARQUET)

$(SWEEP_PARQUET): $(MODEL_TOML) $(CONFIG_ID_FILE) $(PY_SWEEP) | $(STAMP) $(DESIGN_JSON)
	$(CWSTAB) sweep --model $(call sq,$(MODEL_TOML)) $(CONFIG_ARG) --samples $(call sq,$(SWEEP_SAMPLES)) \
		$(call sqlist,$(SWEEP_ARGS)) --out $(call sq,$(SWEEP_DIR))

ifneq ($(SWEEP_SAMPLES),0)
# the report reads the sweep (report.mk passes $(REPORT_SWEEP_ARG) to `cwstab report`)
$(REPORT_MD): $(SWEEP_PARQUET)
$(REPORT_PDF): $(SWEEP_PARQUET)
REPORT_SWEEP_ARG = --sweep $(call sq,$(SWEEP_DIR))
endif
