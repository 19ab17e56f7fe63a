#!/usr/bin/env python3
"""Writes data/example-time-varying.npy: a synthetic time-varying field for
configs/example-time-varying-field.toml (not a paper config).

16 hourly frames (t, y, x) of 30 x 30 cells (3 m apart when loaded with
raster_cell_size = 3): a chlorophyll-like plume drifting east and growing, over a weak
north-south gradient. float32, as model output often is.
Usage: python3 scripts/make_time_varying_example.py [OUT]
"""
import sys

import numpy as np

nt, ny, nx, cell = 16, 30, 30, 3.0
t = np.arange(nt, dtype=float)[:, None, None]
y = (np.arange(ny) * cell)[None, :, None]
x = (np.arange(nx) * cell)[None, None, :]
cx = 20.0 + 3.5 * t
cy = 45.0 + 10.0 * np.sin(2 * np.pi * t / 16.0)
plume = (8.0 + 0.4 * t) * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * 12.0 ** 2))
z = (5.0 + 0.03 * y + plume).astype("<f4")
np.save(sys.argv[1] if len(sys.argv) > 1 else "data/example-time-varying.npy", z)
