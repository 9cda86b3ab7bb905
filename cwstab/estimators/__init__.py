"""Disturbance observers as a block of their own: design (gains) and the runtime estimator behind one interface."""
