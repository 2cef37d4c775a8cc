"""The control process: the engine stepped once per period in its own OS process.

- `commands`: what the server asks of it (frozen dataclasses sent over a pipe);
- `messages`: what it reports back (frozen dataclasses in length-prefixed frames);
- `framing`: the message pipe's framing, non-blocking on the child's side;
- `pace`: real time, a speed-up factor, or as fast as the CPU allows;
- `ring`: the shared-memory ring every sample is published into;
- `backends`: the rig backend `--io` names; `rig_session`: the sessions the loop opens
  on it (a run's, a rig change's, a link brought back) and the simulated rig's faults;
- `run_driver`: one period of the run (the engine's step, the row, the events, the run's
  end); `handlers`: the commands' work and the latch; `timing`: the period statistics;
- `loop`: the child: pacing, the command pipe, the watchdog, the safe exit;
- `process`: the parent's handle: start, send, read, heartbeat, stop.

The control process owns the state of the rig and of the run it executes: it says when a
run started and how it ended, and it holds the emergency-stop latch. The server records
what it reports and never guesses.
"""
