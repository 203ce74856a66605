//! Simulation and Monte Carlo (paper sections 5–6). To be written.
