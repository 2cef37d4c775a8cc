"""The console's supervisor in the server process: the run queue, the recorder, the
emergency-stop latch as the server sees it, and the replacement of a control process that
exited.

- `supervisor`: `Console`, the one owner of the queue; it records what the control process
  reports and never decides what the control process decides;
- `recorder`: the ring's rows of the active run into 1 s trace blocks, every loss counted;
- `cpus`: keeping the server's threads off the control loop's CPU.
"""
