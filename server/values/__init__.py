"""Plain values the server's rooms hand each other and out (`json_ready`: the engine's
figures as JSON, UTC timestamps). The bottom room: it imports nothing of the server, so
the control process (no database) and the store (no control process) can both use it."""
