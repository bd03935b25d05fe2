"""Studies built on :func:`rvmodel.simulate`: validation against the paper's Table 3,
calibration, sweeps of many operating points, and the paper's figures."""
