"""The console database's Alembic revisions (env.py, versions/), installed with the wheel as
`tribo.migrations` so an installed console upgrades its own database. Nothing here is
imported by the application: Alembic loads env.py and the revisions from this folder."""
