# `make fuzz` (not part of `make test`): the fuzz suite's long profile, at least 20 000 examples over
# the log loader, model/config loading, the CLI entry points and the closed-loop property tests
# (tests/test_fuzz_*.py with CWSTAB_FUZZ=long). Prints the example count and the number of
# foreign exceptions (anything but cwstab's own one-line error); `make test` runs the same
# properties with a few examples each. bench/bench_fuzz.py is the same run, counted in `make bench`.
.PHONY: fuzz
fuzz: $(STAMP)
	$(BIN)/python bench/bench_fuzz.py
