"""The console's HTTP API: `app` wires the routes (one module per tag in `routes/`), the
models of the OpenAPI document (`models`), the refusals and strict JSON bodies (`errors`),
the document's request bodies typed by the real models (`openapi`), a run's test section
(`run_metadata`, shared with `tribo run --test`), the connection limits uvicorn lacks
(`connection_limits`, for `tribo serve`) and the dashboard's static files (`dashboard`).

Importing this package imports none of them: `tribo run --test` uses the test section's
model without FastAPI.
"""
