"""Calibration from rig recordings: the recording format, the fit (multiple shooting + IPOPT),
replay. Above `sim` (it drives the plant) and below the benches and the CLI."""
