"""A `BtTree` as BehaviorTree.CPP v4 XML, the way `BT::WriteTreeToXML` writes one.

    <root BTCPP_format="4" main_tree_to_execute="MainTree">
        <BehaviorTree ID="MainTree">
            <Sequence name="Mission" _uid="1"> … </Sequence>
        </BehaviorTree>
        <TreeNodesModel>
            <Action ID="FollowLine"> <input_port name="edge" type="std::string"/> … </Action>
        </TreeNodesModel>
    </root>

Each node is an element named by its ID (BT.CPP 4's compact form) with `name`, `_uid`
(BT.CPP ignores attributes starting with `_` when it builds a tree; Groot2 reads them)
and its ports as attributes. The `TreeNodesModel` declares every custom ID once, with its
kind and input ports (types as BT.CPP demangles them: `double`, `int`, `bool`,
`std::string`), which is what Groot2 needs to draw nodes it has no plugin for. Built-in
IDs are not declared (BT.CPP's `WriteTreeToXML(tree, true, false)` leaves them out too).
"""

from __future__ import annotations

from xml.etree import ElementTree as ET

from gridbt.telemetry.groot.model import BUILTIN_IDS, BtNode, BtTree


def tree_xml(tree: BtTree, uids: bool = True) -> str:
    """The tree as BT.CPP v4 XML text (module doc); `uids` adds the `_uid` attributes."""
    root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": tree.tree_id})
    # `_fullpath` "" marks the main tree, as WriteTreeToXML's metadata does
    bt = ET.SubElement(root, "BehaviorTree",
                       {"ID": tree.tree_id, **({"_fullpath": ""} if uids else {})})

    def add(node: BtNode, parent: ET.Element) -> None:
        attrs = {"name": node.name}
        if uids:
            attrs["_uid"] = str(node.uid)
        attrs.update(node.ports)
        elem = ET.SubElement(parent, node.tag, attrs)
        for child in node.children:
            add(child, elem)

    add(tree.root, bt)
    models = ET.SubElement(root, "TreeNodesModel")
    kinds: dict[str, str] = {}
    ports: dict[str, dict[str, str]] = {}    # per custom ID, every port any of its nodes has
    for node in tree.nodes:
        if node.tag not in BUILTIN_IDS:
            kinds.setdefault(node.tag, node.kind)
            for port, value in node.ports.items():
                ports.setdefault(node.tag, {}).setdefault(port, value)
    for tag in sorted(kinds):
        model = ET.SubElement(models, kinds[tag], {"ID": tag})
        for port, value in sorted(ports.get(tag, {}).items()):
            ET.SubElement(model, "input_port", {"name": port, "type": _port_type(value)})
    ET.indent(root, space="    ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _port_type(value: str) -> str:
    """The C++ type BT.CPP would declare for a port written as `value`."""
    if value in ("true", "false"):
        return "bool"
    try:
        int(value)
        return "int"
    except ValueError:
        pass
    try:
        float(value)
        return "double"
    except ValueError:
        return "std::string"
