"""A hostile plugin: it raises KeyboardInterrupt while being imported."""
raise KeyboardInterrupt
