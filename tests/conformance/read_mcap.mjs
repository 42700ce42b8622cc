// Reads an MCAP file with @mcap/core (indexed reader: footer, summary, chunk indexes, CRCs) and
// decodes every message with Foxglove's OMG IDL + CDR libraries, using only the schemas stored
// in the file. Prints one JSON line: per topic the message count and the first message decoded.
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { decompress as zstdDecompress } from "fzstd";
import idlParser from "@foxglove/omgidl-parser";
import idlSerialization from "@foxglove/omgidl-serialization";

const { parseIDL } = idlParser;
const { MessageReader } = idlSerialization;

const file = await open(process.argv[2], "r");
const size = (await file.stat()).size;
const readable = {
  size: async () => BigInt(size),
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await file.read(buffer, 0, Number(length), Number(offset));
    return buffer;
  },
};
// zstd chunks are decompressed by an independent implementation (fzstd), not by our libzstd.
const decompressHandlers = {
  zstd: (buffer, decompressedSize) => {
    const out = zstdDecompress(buffer);
    if (BigInt(out.byteLength) !== decompressedSize) {
      throw new Error(`zstd chunk: ${out.byteLength} bytes, expected ${decompressedSize}`);
    }
    return out;
  },
};
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
const decoders = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  if (schema.encoding !== "omgidl" || channel.messageEncoding !== "cdr") {
    throw new Error(`${channel.topic}: unexpected encodings ${schema.encoding}/${channel.messageEncoding}`);
  }
  const definitions = parseIDL(new TextDecoder().decode(schema.data));
  decoders.set(id, new MessageReader(schema.name, definitions));
}
const topics = {};
for await (const message of reader.readMessages()) {
  const channel = reader.channelsById.get(message.channelId);
  const decoded = decoders.get(message.channelId).readMessage(message.data);
  const entry = (topics[channel.topic] ??= { count: 0, first: null });
  if (entry.count === 0) entry.first = decoded;
  entry.count += 1;
}
const replacer = (_key, value) => {
  if (typeof value === "bigint") return value.toString();
  if (ArrayBuffer.isView(value)) return Array.from(value).slice(0, 8);
  return value;
};
const compression = [...new Set(reader.chunkIndexes.map((c) => c.compression))].join(",");
console.log(JSON.stringify({ chunks: reader.chunkIndexes.length, compression, topics }, replacer));
await file.close();
