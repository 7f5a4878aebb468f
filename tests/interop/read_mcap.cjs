#!/usr/bin/env node
// Run files read by Foxglove's own reader, @mcap/core (the library Foxglove opens files
// with): an independent implementation of the MCAP format, beside Python's `mcap`.
//
//   NODE_PATH=DIR/node_modules node tests/interop/read_mcap.cjs FILE.mcap...
//   (DIR from `npm install --prefix DIR @mcap/core fzstd`)
//
// Reference: the MCAP specification as @mcap/core implements it. Measure, per file: the
// stream reader (every record in order, chunk CRCs checked) and the indexed reader (summary,
// chunk indexes and message indexes, as Foxglove seeks) must both succeed and yield the same
// number of messages, with a footer. Tolerance: exact. Prints one line per file.
"use strict";
const fs = require("fs");
const { McapStreamReader, McapIndexedReader } = require("@mcap/core");
const fzstd = require("fzstd");

const decompressHandlers = {
  zstd: (buffer, size) => fzstd.decompress(buffer, new Uint8Array(Number(size))),
};

function streamRead(bytes) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(bytes);
  let messages = 0;
  let footer = false;
  for (let r; (r = reader.nextRecord()); ) {
    if (r.type === "Message") messages++;
    if (r.type === "Footer") footer = true;
  }
  if (!reader.done()) throw new Error("the stream reader did not reach the end of the file");
  if (!footer) throw new Error("no footer");
  return messages;
}

async function indexedRead(bytes) {
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  let messages = 0;
  let last = -1n;
  for await (const m of reader.readMessages()) {
    if (m.logTime < last) throw new Error("messages out of log-time order");
    last = m.logTime;
    messages++;
  }
  const meta = [];
  for await (const m of reader.readMetadata()) meta.push(m.name);
  return { messages, channels: reader.channelsById.size, meta };
}

(async () => {
  const files = process.argv.slice(2);
  if (files.length === 0) {
    console.error("usage: node tests/interop/read_mcap.cjs FILE.mcap...");
    process.exit(2);
  }
  let failed = 0;
  for (const file of files) {
    try {
      const bytes = new Uint8Array(fs.readFileSync(file));
      const streamed = streamRead(bytes);
      const indexed = await indexedRead(bytes);
      if (streamed !== indexed.messages) {
        throw new Error(`stream reader ${streamed} messages, indexed reader ${indexed.messages}`);
      }
      console.log(`${file}: ${streamed} messages, ${indexed.channels} channels, metadata ${indexed.meta.join(",")} (@mcap/core stream and indexed readers)`);
    } catch (e) {
      failed++;
      console.log(`${file}: FAILED: ${e.message}`);
    }
  }
  if (failed) {
    console.error(`${failed} of ${files.length} files failed @mcap/core`);
    process.exit(1);
  }
})();
