"""A broken plugin: its import raises."""
raise RuntimeError("this plugin is broken")
