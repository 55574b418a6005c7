"""BehaviorTree.CPP and Groot2 for gridbt: the tree as BT.CPP v4 XML (`xml`), Groot2's log
files (`btlog`) and its live monitor protocol over ZMQ (`server`, needs `gridbt[groot]`).
See docs/groot2.md."""
