"""The physics layer: pure numpy functions of the paper's model (channel, energy,
topology, rate maps, random streams). Nothing here imports SimPy or numba."""
