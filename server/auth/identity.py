"""Who is asking: an account through a session or a token, the local mode, or the CLI."""

from __future__ import annotations

from dataclasses import dataclass

from tribo.server.auth.roles import Role

LOCAL = "local"
"""The name the local mode acts under (requests from the console's own machine while no
account exists)."""
CLI = "cli"
"""The name of changes made with the command line (`tribo user ...`, `tribo token ...`)."""


@dataclass(frozen=True)
class Identity:
    name: str
    role: Role
    via: str
    """session, token, local or cli."""
    user_id: int | None = None
    token_id: int | None = None

    @property
    def label(self) -> str:
        """How records name it: `alice`, `alice (token 3)`, `local`."""
        return f"{self.name} (token {self.token_id})" if self.via == "token" else self.name
