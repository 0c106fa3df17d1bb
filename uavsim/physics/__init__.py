"""The physics layer: pure functions on numpy arrays of the paper's model (channel, energy,
topology, rate maps, random streams). Nothing here imports SimPy; numba only compiles the
machine-independent log2 and power of ``transcendental`` (issue 20)."""
