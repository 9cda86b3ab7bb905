# The report pipeline (owned by the report work; for now: the closed-loop comparison only).
.PHONY: report
report: $(STAMP)
	$(BIN)/cwstab compare --out reports
