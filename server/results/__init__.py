"""What is computed from a stored run for people to look at: its trace thinned to a
plottable size (`series`), read from the store a few columns at a time."""
