// An MCAP check that shares no code with armada's writer: reads FILE.mcap with @mcap/core twice,
// through the summary and indexes (McapIndexedReader) and front to back (McapStreamReader), and
// decodes every message with protobufjs from the schema the file itself carries.
//
//   node check_mcap.mjs FILE.mcap --expect EXPECT.json [--same-as OTHER.mcap]
//
// With --same-as, every /arm<id>/joint_state, /command and /ee_position message of FILE must equal
// OTHER's (a distributed lockstep run's record against armada sim's), field by field apart from
// stamp_ns (wall clock), in step order.
//
// EXPECT.json: {"channels": {"/arm1/joint_state": {"schema": "armada.telemetry.JointState",
// "messages": 20001}, ...}, "exact": true}; with "exact" the file has these channels and no others;
// "min_messages" instead of "messages" sets a floor.
// Prints {"<topic>": {"schema": ..., "messages": ...}, ...} on one line; exits 1 with
// `check_mcap: <what failed>` otherwise.
import { open, readFile } from 'node:fs/promises';
import { createReadStream } from 'node:fs';
import { McapIndexedReader, McapStreamReader } from '@mcap/core';
import protobuf from 'protobufjs';
import descriptor from 'protobufjs/ext/descriptor.js';

class CheckError extends Error {}

function fail(message) {
  throw new CheckError(message);
}

function parseArgs(argv) {
  const args = { file: null, expect: null, sameAs: null };
  for (let i = 0; i < argv.length; i++) {
    if (argv[i] === '--expect') args.expect = argv[++i];
    else if (argv[i] === '--same-as') args.sameAs = argv[++i];
    else if (!args.file && !argv[i].startsWith('--')) args.file = argv[i];
    else fail(`unknown argument ${argv[i]} (usage: check_mcap.mjs FILE.mcap --expect EXPECT.json)`);
  }
  if (!args.file || !args.expect) fail('usage: check_mcap.mjs FILE.mcap --expect EXPECT.json');
  return args;
}

// McapIndexedReader's IReadable over a file: offsets and lengths arrive as BigInt.
function fileReadable(handle, size) {
  return {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const start = Number(offset);
      const count = Number(length);
      if (!Number.isSafeInteger(start) || !Number.isSafeInteger(count) || start + count > size) {
        fail(`read of ${length} bytes at ${offset} is outside the file (${size} bytes)`);
      }
      const buffer = Buffer.alloc(count);
      let done = 0;
      while (done < count) {
        const { bytesRead } = await handle.read(buffer, done, count - done, start + done);
        if (bytesRead === 0) fail(`file ended at ${start + done} while reading ${count} bytes at ${start}`);
        done += bytesRead;
      }
      return new Uint8Array(buffer.buffer, buffer.byteOffset, count);
    },
  };
}

async function readIndexed(path) {
  const handle = await open(path, 'r');
  try {
    const { size } = await handle.stat();
    const reader = await McapIndexedReader.Initialize({ readable: fileReadable(handle, size) });
    const counts = new Map();
    for await (const message of reader.readMessages()) {
      if (!reader.channelsById.has(message.channelId)) {
        fail(`indexed reader: message on channel ${message.channelId}, which the summary does not list`);
      }
      counts.set(message.channelId, (counts.get(message.channelId) ?? 0) + 1);
    }
    return { reader, counts };
  } finally {
    await handle.close();
  }
}

// Front to back, handing each message to onMessage as it comes: a record holds a few hundred
// thousand messages, more than is worth keeping in memory.
async function readStream(path, onMessage) {
  const reader = new McapStreamReader();
  const schemas = new Map();
  const channels = new Map();
  let messages = 0;
  for await (const piece of createReadStream(path, { highWaterMark: 4 << 20 })) {
    reader.append(new Uint8Array(piece.buffer, piece.byteOffset, piece.byteLength));
    for (let record; (record = reader.nextRecord()); ) {
      if (record.type === 'Schema') {
        const seen = schemas.get(record.id);
        // The summary repeats schemas; a repeat that differs means two schemas share one id.
        if (seen && (seen.name !== record.name || seen.encoding !== record.encoding ||
                     Buffer.compare(Buffer.from(seen.data), Buffer.from(record.data)) !== 0)) {
          fail(`schema id ${record.id} is written twice with different contents`);
        }
        schemas.set(record.id, record);
      } else if (record.type === 'Channel') {
        channels.set(record.id, record);
      } else if (record.type === 'Message') {
        messages += 1;
        onMessage(record, channels.get(record.channelId), schemas);
      }
    }
  }
  if (!reader.done()) fail('stream reader: the file ends before its footer and closing magic');
  return { schemas, channels, messages };
}

function loadType(id, schema) {
  if (!schema) fail(`a channel names schema ${id}, which precedes none of its messages in the file`);
  if (schema.encoding !== 'protobuf') {
    fail(`schema ${id} (${schema.name}) has encoding "${schema.encoding}", expected "protobuf"`);
  }
  let root;
  try {
    const set = descriptor.FileDescriptorSet.decode(schema.data);
    root = protobuf.Root.fromDescriptor(set, { keepCase: true });
  } catch (error) {
    fail(`schema ${id} (${schema.name}): its data is not a FileDescriptorSet protobufjs can load: ${error.message}`);
  }
  try {
    return root.lookupType(schema.name);
  } catch {
    fail(`schema ${id}: its FileDescriptorSet has no message type ${schema.name}`);
  }
}

// Per arm channel, its messages decoded (stamp_ns dropped) as JSON text, sorted by step.
const ARM_CHANNEL = /^\/arm\d+\/(joint_state|command|ee_position)$/;
async function armSamples(path) {
  const types = new Map();
  const samples = new Map();
  await readStream(path, (message, channel, schemas) => {
    if (!ARM_CHANNEL.test(channel.topic)) return;
    if (!types.has(channel.schemaId)) types.set(channel.schemaId, loadType(channel.schemaId, schemas.get(channel.schemaId)));
    const type = types.get(channel.schemaId);
    const object = type.toObject(type.decode(message.data), { longs: String, defaults: true });
    delete object.stamp_ns;
    if (!samples.has(channel.topic)) samples.set(channel.topic, []);
    samples.get(channel.topic).push(object);
  });
  for (const list of samples.values()) list.sort((a, b) => Number(BigInt(a.step) - BigInt(b.step)));
  return samples;
}

async function compareArmSamples(file, other) {
  const [mine, theirs] = [await armSamples(file), await armSamples(other)];
  const topics = [...new Set([...mine.keys(), ...theirs.keys()])].sort();
  let compared = 0;
  for (const topic of topics) {
    const a = mine.get(topic) ?? [];
    const b = theirs.get(topic) ?? [];
    if (a.length !== b.length) fail(`${topic}: ${a.length} messages here, ${b.length} in ${other}`);
    for (let i = 0; i < a.length; i++) {
      const [x, y] = [JSON.stringify(a[i]), JSON.stringify(b[i])];
      if (x !== y) fail(`${topic}: message ${i} differs from ${other}: ${x} against ${y}`);
    }
    compared += a.length;
  }
  if (compared === 0) fail(`no arm channel messages to compare with ${other}`);
  return compared;
}

async function check(args) {
  let expect;
  try {
    expect = JSON.parse(await readFile(args.expect, 'utf8'));
  } catch (error) {
    fail(`cannot read ${args.expect}: ${error.message}`);
  }

  let indexed;
  try {
    indexed = await readIndexed(args.file);
  } catch (error) {
    if (error instanceof CheckError) throw error;
    fail(`indexed reader: ${error.message}`);
  }

  const types = new Map();
  const counts = new Map();
  const lastLogTime = new Map();
  const onMessage = (message, channel, schemas) => {
    if (channel.messageEncoding !== 'protobuf') {
      fail(`channel ${channel.topic} has message encoding "${channel.messageEncoding}", expected "protobuf"`);
    }
    if (!types.has(channel.schemaId)) {
      types.set(channel.schemaId, loadType(channel.schemaId, schemas.get(channel.schemaId)));
    }
    // File order: the indexed reader hands messages out sorted by log time, so only this pass can
    // see a channel whose log times go backwards.
    const last = lastLogTime.get(message.channelId);
    if (last !== undefined && message.logTime < last) {
      fail(`${channel.topic}: log time ${message.logTime} ns after ${last} ns`);
    }
    lastLogTime.set(message.channelId, message.logTime);
    try {
      types.get(channel.schemaId).decode(message.data);
    } catch (error) {
      fail(`${channel.topic}: message at log time ${message.logTime} ns does not decode as ` +
           `${schemas.get(channel.schemaId).name}: ${error.message}`);
    }
    counts.set(message.channelId, (counts.get(message.channelId) ?? 0) + 1);
  };
  let stream;
  try {
    stream = await readStream(args.file, onMessage);
  } catch (error) {
    if (error instanceof CheckError) throw error;
    fail(`stream reader: ${error.message}`);
  }

  const { reader } = indexed;
  const summary = {};
  for (const [id, channel] of stream.channels) {
    if (channel.topic in summary) fail(`topic ${channel.topic} has two channels`);
    const listed = reader.channelsById.get(id);
    if (!listed || listed.topic !== channel.topic || listed.schemaId !== channel.schemaId) {
      fail(`channel ${id} (${channel.topic}) is missing from the summary or differs there`);
    }
    const schema = stream.schemas.get(channel.schemaId);
    if (!schema) fail(`channel ${channel.topic} names schema ${channel.schemaId}, which the file does not hold`);
    if (!types.has(channel.schemaId)) types.set(channel.schemaId, loadType(channel.schemaId, schema));
    const messages = counts.get(id) ?? 0;
    const viaIndex = indexed.counts.get(id) ?? 0;
    if (viaIndex !== messages) {
      fail(`${channel.topic}: ${messages} messages front to back but ${viaIndex} through the indexes`);
    }
    const stated = reader.statistics?.channelMessageCounts.get(id);
    if (stated !== undefined && stated !== BigInt(messages)) {
      fail(`${channel.topic}: the Statistics record says ${stated} messages, the file holds ${messages}`);
    }
    summary[channel.topic] = { schema: schema.name, messages };
  }
  for (const id of reader.channelsById.keys()) {
    if (!stream.channels.has(id)) fail(`the summary lists channel ${id}, which the data section never defines`);
  }
  if (reader.statistics && reader.statistics.messageCount !== BigInt(stream.messages)) {
    fail(`the Statistics record says ${reader.statistics.messageCount} messages, the file holds ${stream.messages}`);
  }

  const wanted = expect.channels ?? {};
  for (const [topic, want] of Object.entries(wanted)) {
    const got = summary[topic];
    if (!got) fail(`channel ${topic} is missing`);
    if (want.schema !== undefined && got.schema !== want.schema) {
      fail(`${topic}: schema ${got.schema}, expected ${want.schema}`);
    }
    if (want.messages !== undefined && got.messages !== want.messages) {
      fail(`${topic}: ${got.messages} messages, expected ${want.messages}`);
    }
    // Channels whose count depends on timing (status changes of a distributed run) give a floor.
    if (want.min_messages !== undefined && got.messages < want.min_messages) {
      fail(`${topic}: ${got.messages} messages, expected at least ${want.min_messages}`);
    }
  }
  if (expect.exact) {
    const extra = Object.keys(summary).filter((topic) => !(topic in wanted));
    if (extra.length) fail(`unexpected channels ${extra.join(', ')}`);
  }
  return summary;
}

try {
  const args = parseArgs(process.argv.slice(2));
  const summary = await check(args);
  if (args.sameAs) summary.same_as = { file: args.sameAs, messages: await compareArmSamples(args.file, args.sameAs) };
  process.stdout.write(`${JSON.stringify(summary)}\n`);
} catch (error) {
  process.stderr.write(`check_mcap: ${error instanceof CheckError ? error.message : error.stack}\n`);
  process.exitCode = 1;
}
