# The guide's mission (docs/extending.md): the lab's A→D→G→H→I path, with the example
# guard above the route and two actions at H. Run it from this folder:
#   gridbt run mylab.yaml --trace run.jsonl      gridbt dot mylab.yaml
name: mylab
grid:
  name: lab path
  nodes: {A: [0, 0], D: [0, 1000], G: [0, 2000], H: [1000, 2000], I: [2000, 2000]}
  edges:
    - [A, D, 1, {both: true}]
    - [D, G, 1, {both: true}]
    - [G, H, 1, {both: true}]
    - [H, I, 1, {both: true}]
start: {node: A, heading: N}
goal: {node: I}
behaviours:
  guards:
    - {use: "mylab.guards:BatteryBelow", priority: after battery, args: {min_v: 23},
       reason: battery below 23 V}
  at_nodes:
    H:
      - {use: "mylab.actions:MarkVisit", args: {path: visits.jsonl}}
      - {use: wait, args: {seconds: 2}}
