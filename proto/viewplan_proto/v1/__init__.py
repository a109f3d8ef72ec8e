"""viewplan.v1 messages and the ViewPlanner service stubs."""
