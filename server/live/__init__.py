"""The live stream (`WS /ws/live`): one reader of the sample ring, frames encoded once for
every client (`stream`)."""
