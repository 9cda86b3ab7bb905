# DAQP's C sources (third-party, MIT) for the exported constrained controller: the pinned sdist from
# PyPI (version and SHA-256 in cwstab/export/c_build.py), unpacked to build/daqp-src, never committed.
# `make test` and `make bench` fetch it first (TEST_PREREQS). Tests also honour CWSTAB_DAQP_SRC.
DAQP_SRC := build/daqp-src
DAQP_VERSION := $(shell sed -n 's/^DAQP_VERSION = "\(.*\)"/\1/p' cwstab/export/c_build.py)
DAQP_STAMP := $(DAQP_SRC)/.fetched-$(DAQP_VERSION)
TEST_PREREQS += $(DAQP_STAMP)

.PHONY: daqp
daqp: $(DAQP_STAMP)

$(DAQP_STAMP): | $(STAMP)
	rm -rf $(DAQP_SRC)
	$(BIN)/cwstab fetch-daqp $(DAQP_SRC)
	touch $@
