"""One module per file format that crosses a command boundary, with its writer and its reader together.

``design_json`` (design.json), ``design_dir`` (what the report reads of a design directory),
``footprint_json`` (the firmware build's footprint.json), ``metrics_csv``, ``trajectories_csv`` and
``torque_study_csv`` (the outputs of ``cwstab compare``); ``model_toml``, ``sweep`` and ``tune`` are
added by the identification, sweep and tuning work. Producers and consumers (the steps, the
report) read and write these files only through these modules.
"""
