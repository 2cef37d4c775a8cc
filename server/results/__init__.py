"""What a run's data becomes for people and their tools: its trace thinned to a plottable
size (`series`, read from the store a few columns at a time) and its trace and Stribeck
curve as CSV text (`csv_writer`: the API's downloads, the reports' bundles and `tribo run`'s
files print the same characters). Importing this package imports neither: `tribo run`
uses the CSV writer without the store."""
