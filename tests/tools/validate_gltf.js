// The Khronos glTF validator on one file: prints its report's issue counts and messages as
// JSON on stdout. Usage: node validate_gltf.js <node_modules folder> <file.glb>
const path = require("path");
const fs = require("fs");
const validator = require(path.join(process.argv[2], "gltf-validator"));
const file = process.argv[3];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {uri: path.basename(file), maxIssues: 200})
  .then((report) => {
    const messages = report.issues.messages.map((m) => ({code: m.code, severity: m.severity, message: m.message,
                                                         pointer: m.pointer}));
    console.log(JSON.stringify({numErrors: report.issues.numErrors, numWarnings: report.issues.numWarnings,
                                info: report.info, messages}));
  })
  .catch((error) => { console.error(String(error)); process.exit(2); });
