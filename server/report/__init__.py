"""A run's report and download bundle, made on the server from one content model.

`content` reads a run (from the store, or from a headless run's folder) into one plain,
JSON-ready dict: what a pin-on-disk test report states (ASTM G99's list: materials, load,
speed, track radius, sliding distance, duration, environment; friction statistics; wear;
the recipe, the tuning, the rig-model and software versions) and decimated plot series.
`present` lays that dict out as sections of printed text, once, so the HTML page (`html`)
and the PDF (`pdf`) print the same values; `plots` draws the same figures for both;
`bundle` zips the run's files with the report.
"""
