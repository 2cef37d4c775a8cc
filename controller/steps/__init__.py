"""Recipe steps, one module per step family (`family.StepFamily`): its schema, the state
machine that runs it, its traits, its label and its duration estimate; registered once in
`registry`. `base` is what every step is, `schema` what every step's schema shares,
`figures` the figures several steps keep."""
