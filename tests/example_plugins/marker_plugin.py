"""A module that leaves a mark when imported: a scenario naming it must never import it."""
import os

with open(os.environ.get("UAVSIM_MARKER", "uavsim-marker-was-imported"), "w") as f:
    f.write("imported\n")
