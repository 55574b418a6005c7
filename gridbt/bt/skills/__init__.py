"""The long-running actions of a route: follow the tape along an edge, turn in place."""
