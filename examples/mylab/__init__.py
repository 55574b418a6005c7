"""Example gridbt plugins (docs/extending.md): a condition, a guard and a node action."""
