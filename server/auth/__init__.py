"""Accounts, roles and who is asking: passwords (argon2id), browser sessions, API tokens,
the local mode, and the role each route needs. The accounts are kept by the store
(`server.storage.accounts`), which builds on the roles and secrets defined here; the
authenticator is handed the store's accounts (`AccountLookup`) and imports nothing of
storage."""
