# Train camera config: intrinsics, mounting, stocks it ranges against.
# Schema version 1; field reference: docs/configuration.md.
# Comments are regenerated from the schema on each write: keep notes in a notes/description field.
schema_version: 1  # file format version
train_id: "TWL-EXAMPLE-B"  # train id; must match the file name
stock: "mtr-m-train-twl"  # this train's own stock (rolling_stock/<id>.yaml)
target_stocks: ["mtr-m-train-twl"]  # stocks this train may range against
description: "example train: not yet calibrated"  # free text
mounting:  # camera mounting
  nominal_pitch_deg: 8.0  # [deg] design pitch, positive = optical axis below the horizon
  pitch_tolerance_deg: 0.5  # [deg] allowed |measured - nominal| pitch
  height_above_rail_m: 3.5  # [m] optical centre above the rail top
history: []  # earlier calibrations, oldest first
last_write:  # written by the tools
  at: "2026-12-13T09:26:05Z"  # UTC time of the write
  command: "fleet new (example)"  # the command line that wrote it
