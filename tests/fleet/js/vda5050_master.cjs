// A second third-party master for the slow run: vda-5050-lib's MasterController (VDA 5050
// 2.0, npm) assigns gridbt vehicle r1 an order A→D→G with a 1 s HARD `wait` at D and prints
// each event it reports as one JSON line; exit 0 once the order is processed without error.
// Usage: node vda5050_master.cjs mqtt://127.0.0.1:PORT
"use strict";
const { MasterController, BlockingType } = require("vda-5050-lib");

const broker = process.argv[2];
const agv = { manufacturer: "gridbt", serialNumber: "r1" };
const say = (event, extra) => console.log(JSON.stringify({ event, ...extra }));

async function main() {
    const mc = new MasterController({ interfaceName: "uagv", transport: { brokerUrl: broker },
                                      vdaVersion: "2.0.0" });
    await mc.start();
    // wait for the vehicle to come ONLINE (an order sent before it subscribed is lost)
    await new Promise((resolve) => mc.trackAgvs((id, state) => {
        if (id.serialNumber === agv.serialNumber && state === "ONLINE") resolve();
    }));
    say("online", {});
    const node = (id, seq, x, y, actions) => ({ nodeId: id, sequenceId: seq, released: true,
        nodePosition: { x, y, mapId: "lab3x3" }, actions: actions || [] });
    const order = {
        orderId: "npm-1", orderUpdateId: 0,
        nodes: [node("A", 0, 0, 0), node("D", 2, 0, 1, [{ actionId: "w1", actionType: "wait",
                 blockingType: BlockingType.Hard, actionParameters: [{ key: "seconds", value: 1 }] }]),
                node("G", 4, 0, 2)],
        edges: [{ edgeId: "AD", sequenceId: 1, startNodeId: "A", endNodeId: "D", released: true, actions: [] },
                { edgeId: "DG", sequenceId: 3, startNodeId: "D", endNodeId: "G", released: true, actions: [] }],
    };
    const done = new Promise((resolve) => {
        mc.assignOrder(agv, order, {
            onOrderProcessed: (err, byCancel, active, ctx) => {
                say("processed", { error: err ? String(err.message || err) : null, byCancel, active,
                                   lastNodeId: ctx.state.lastNodeId });
                resolve(err ? 1 : 0);
            },
            onNodeTraversed: (n) => say("node", { nodeId: n.nodeId }),
            onActionStateChanged: (s) => say("action", { actionId: s.actionId, status: s.actionStatus }),
        }).catch((e) => { say("assign failed", { error: String(e) }); resolve(1); });
    });
    const timeout = new Promise((resolve) => setTimeout(() => { say("timeout", {}); resolve(1); }, 60000));
    const code = await Promise.race([done, timeout]);
    await mc.stop();
    process.exit(code);
}
main().catch((e) => { say("crashed", { error: String(e && e.stack || e) }); process.exit(1); });
