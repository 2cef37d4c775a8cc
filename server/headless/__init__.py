"""Runs without the console (`tribo run`, `tribo identify`): the engine stepped as fast as
the CPU allows, or paced for a rig behind a bridge, its trace and summary written into a
folder. `run`: a recipe to completion and its files; `folder`: which files make a folder a
run's (light: the command line names them without loading the engine); `commissioning`:
the commissioning recipe run headless, and a model.json read back."""
