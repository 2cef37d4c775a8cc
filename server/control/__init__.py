"""The control process: the engine stepped once per period in its own OS process.

- `commands`: what the server asks of it (frozen dataclasses sent over a pipe);
- `messages`: what it reports back (frozen dataclasses in length-prefixed frames);
- `framing`: the message pipe's framing, non-blocking on the child's side;
- `pace`: real time, a speed-up factor, or as fast as the CPU allows;
- `ring`: the shared-memory ring every sample is published into;
- `loop`: the child: pacing, commands, the latch, the watchdog, the safe exit;
- `process`: the parent's handle: start, send, read, heartbeat, stop.

The control process owns the state of the rig and of the run it executes: it says when a
run started and how it ended, and it holds the emergency-stop latch. The server records
what it reports and never guesses.
"""
