"""The console in the server process: the facade (`supervisor.Console`) and its parts,
each a module of one responsibility.

- `supervisor`: `Console`, what the app and the routes hold, and the thread that takes the
  control process's messages (`dispatch`) and offers the next run;
- `state`: what the console knows of the control process, under one lock;
- `host`: the control process and the ring (spawn, restart, requests and replies), with
  `cpus` keeping the server's threads off the control loop's CPU;
- `queue`: queue, cancel, clear, offer; `runs`: a run's record from start to end, with
  `recorder` (the ring's rows into 1 s trace blocks, every loss counted);
- `latch`: the emergency stop, the reset, `trips` and the stops' `receipts`;
- `rig_setup` with `rig_model`: the rig and the rig-model version that tunes its runs;
- `simulation`: the simulated rig's faults and recovery;
- `records` and `recipes`: what the API reads of the store, and the saved recipes;
- `errors`: the 409 and the logged store write.
"""
