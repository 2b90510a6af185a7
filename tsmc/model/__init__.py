"""What every runtime step needs from a compiled model: the coupling of dependent
coordinates, the names converted models record, coordinate labels, loading and summaries."""
