"""Accounts, roles and who is asking: passwords (argon2id), browser sessions, API tokens,
the local mode, and the role each route needs."""
