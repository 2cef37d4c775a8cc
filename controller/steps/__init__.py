"""Recipe steps, one module per step family (`family.StepFamily`): its schema, its traits,
its label, its duration estimate and its rules, registered once in `registry`; beside it,
its `_run` module holds the state machine that runs it (`force` and `force_run`), loaded
only when a run builds one. `base` is what every state machine is, `schema` what every
step's schema shares, `figures` the figures several state machines keep."""
