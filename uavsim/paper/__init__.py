"""The paper layer, on top of the engine: ``uavsim reproduce`` with its report,
figures, sensitivity and scalability studies, the best-cell analysis and ``bench``."""
