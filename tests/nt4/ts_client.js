// The third-party side of fovea's NT4 interop test: ntcore-ts-client@3.1.3 (npm) subscribes through the test
// server to fovea's topics and records names, types, values and timestamps for tests/nt4/run_interop.py.
//   node ts_client.js --port P --seconds S --out results.json [--yaw-rate DEG_PER_S]
// It also publishes /limelight-front/robot_orientation_set (before subscribing: a quirk of this client), which
// fovea reads as a robot input: [90, 0, ...] every 100 ms, or with --yaw-rate a robot turning at that rate, every
// 20 ms as a robot loop would: yaw 90 + rate * (t - t0) deg at CLOCK_MONOTONIC time t, rate deg/s (t0 is written
// to results.json as yaw_start_local_us, so the driver can tell the heading at any time).
'use strict';
const fs = require('fs');
const { NetworkTables, NetworkTablesTypeInfos } = require('ntcore-ts-client');

function arg(name, fallback) {
  const i = process.argv.indexOf('--' + name);
  return i >= 0 ? process.argv[i + 1] : fallback;
}
const port = Number(arg('port', '5810'));
const seconds = Number(arg('seconds', '10'));
const outPath = arg('out', 'ts_results.json');
const yawRate = Number(arg('yaw-rate', '0'));

// CLOCK_MONOTONIC in microseconds (process.hrtime on Linux), so the driver can compare with the server's clock.
const monotonicUs = () => Number(process.hrtime.bigint() / 1000n);

const results = { port, topics: {}, connects: [], errors: [] };
const keep = 400;  // samples kept per topic (bounded memory)

function record(name, type, value, serverTime) {
  let t = results.topics[name];
  if (!t) t = results.topics[name] = { type, count: 0, samples: [] };
  t.count += 1;
  let v = value;
  if (value instanceof Uint8Array || value instanceof ArrayBuffer) v = { bytes: value.byteLength };
  t.samples.push({ ts: serverTime, local_us: monotonicUs(), value: v });
  if (t.samples.length > keep) t.samples.shift();
}

const nt = NetworkTables.getInstanceByURI('127.0.0.1', port);
nt.addRobotConnectionListener((connected) => results.connects.push({ connected, local_us: monotonicUs() }), true);

async function main() {
  const orientation = nt.createTopic('/limelight-front/robot_orientation_set', NetworkTablesTypeInfos.kDoubleArray,
                                     [90, 0, 0, 0, 0, 0]);
  try {
    await orientation.publish();
  } catch (e) {
    results.errors.push('publish: ' + e);
  }
  results.yaw_start_local_us = monotonicUs();
  results.yaw_rate_deg_s = yawRate;
  const yawNow = () => 90 + yawRate * (monotonicUs() - results.yaw_start_local_us) / 1e6;
  const timer = setInterval(() => {
    try {
      orientation.setValue([yawNow(), yawRate, 0, 0, 0, 0]);
    } catch (e) {
      results.errors.push('set: ' + e);
    }
  }, yawRate !== 0 ? 20 : 100);

  // Prefix subscriptions to the sets whose types this client understands; its schema rejects struct type
  // strings ("photonstruct:...", "structschema"), so PhotonVision's scalars are subscribed one by one.
  for (const prefix of ['/fovea/front/', '/limelight-front/']) {
    const topic = nt.createPrefixTopic(prefix);
    topic.subscribe((value, params) => record(params.name, params.type, value, topic.lastChangedTime),
                    { periodic: 0.01, all: true });
  }
  const pv = [['heartbeat', NetworkTablesTypeInfos.kInteger], ['latencyMillis', NetworkTablesTypeInfos.kDouble],
              ['hasTarget', NetworkTablesTypeInfos.kBoolean], ['targetYaw', NetworkTablesTypeInfos.kDouble],
              ['targetPitch', NetworkTablesTypeInfos.kDouble], ['targetPose', NetworkTablesTypeInfos.kDoubleArray]];
  for (const [name, info] of pv) {
    const topic = nt.createTopic('/photonvision/front/' + name, info);
    topic.subscribe((value) => record(topic.name, info[1], value, topic.lastChangedTime), { periodic: 0.01, all: true });
  }
  const version = nt.createTopic('/photonvision/version', NetworkTablesTypeInfos.kString);
  version.subscribe((value) => record(version.name, 'string', value, version.lastChangedTime));

  await new Promise((resolve) => setTimeout(resolve, seconds * 1000));
  clearInterval(timer);
  fs.writeFileSync(outPath, JSON.stringify(results));
  process.exit(0);
}

process.on('uncaughtException', (e) => {
  results.errors.push('uncaught: ' + (e && e.message ? e.message.slice(0, 300) : e));
});
main();
