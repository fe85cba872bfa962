#!/usr/bin/env node
// Validates glTF 2.0 files (.glb or .gltf) with the Khronos glTF validator
// (npm gltf-validator, installed into tools/clients/node_modules by
// scripts/install_deps.sh from the committed package-lock.json).
//
//   node tools/clients/validate_gltf.js FILE.glb [FILE ...]
//
// Prints one JSON line per file:
//   {"file", "validatorVersion", "mimeType", "numErrors", "numWarnings",
//    "numInfos", "numHints", "truncated", "messages": [{"code", "severity",
//    "pointer", "offset", "message"}], "info": {...the report's info...}}
// severity: 0 error, 1 warning, 2 info, 3 hint. A file that cannot be read
// or parsed at all prints {"file", "failure": "..."} and counts as an error.
// Exit status: 0 when no file has an error or a warning, 1 otherwise,
// 2 for bad arguments.
//
// External resources (a .gltf's .bin and images) are read from local files
// next to the asset only; nothing is fetched from the network.
'use strict';

const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

function localResourceLoader(assetPath) {
  return (uri) => new Promise((resolve, reject) => {
    if (/^[a-z][a-z0-9+.-]*:/i.test(uri)) {  // data: URIs are handled by the validator itself
      reject(`external URI not allowed (local files only): ${uri}`);
      return;
    }
    const file = path.resolve(path.dirname(assetPath), decodeURIComponent(uri));
    fs.readFile(file, (err, data) => (err ? reject(err.toString()) : resolve(new Uint8Array(data))));
  });
}

async function validateFile(file) {
  let bytes;
  try {
    bytes = new Uint8Array(fs.readFileSync(file));
  } catch (e) {
    return { file, failure: `cannot read: ${e.message}` };
  }
  let report;
  try {
    report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 0,  // unlimited
      writeTimestamp: false,
      externalResourceFunction: localResourceLoader(file),
    });
  } catch (e) {
    return { file, failure: String(e) };
  }
  const issues = report.issues || {};
  return {
    file,
    validatorVersion: report.validatorVersion,
    mimeType: report.mimeType,
    numErrors: issues.numErrors,
    numWarnings: issues.numWarnings,
    numInfos: issues.numInfos,
    numHints: issues.numHints,
    truncated: issues.truncated,
    messages: (issues.messages || []).map((m) => {
      const out = { code: m.code, severity: m.severity, message: m.message };
      if (m.pointer !== undefined) out.pointer = m.pointer;
      if (m.offset !== undefined) out.offset = m.offset;
      return out;
    }),
    info: report.info,
  };
}

async function main(argv) {
  const files = argv.slice(2);
  if (files.length === 0 || files.some((f) => f === '-h' || f === '--help')) {
    process.stderr.write('usage: node tools/clients/validate_gltf.js FILE.glb [FILE ...]\n');
    return 2;
  }
  let bad = false;
  for (const file of files) {
    const result = await validateFile(file);
    process.stdout.write(JSON.stringify(result) + '\n');
    if (result.failure !== undefined || result.numErrors > 0 || result.numWarnings > 0) bad = true;
  }
  return bad ? 1 : 0;
}

main(process.argv).then((code) => { process.exitCode = code; },
                        (e) => { process.stderr.write(`validate_gltf: ${e && e.stack || e}\n`); process.exitCode = 2; });
