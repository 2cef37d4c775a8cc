"""The console's HTTP API: `app` wires the routes (one module per tag in `routes/`), the
models of the OpenAPI document (`models`), the refusals and strict JSON bodies (`errors`),
the document's request bodies typed by the real models (`openapi`), the CSV writer
(`csv_writer`, shared with `tribo run`) and the dashboard's static files (`dashboard`).

Importing this package imports none of them: `tribo run` uses the CSV writer without
FastAPI.
"""
