"""py_trees behaviours that are not skills: guards, route planning, operator control, safe stop."""
