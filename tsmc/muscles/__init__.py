"""OpenSim's muscle models, vectorised over muscles and samples (one module per type)."""
